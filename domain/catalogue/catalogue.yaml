# The catalogue's index (docs/simulator.md): the shoe type commands use when none is named (cell run,
# cell devices --sim, cell bench counts/timing), so no code names a type. It must be a file under shoes/.
# (The paper's types, which the bench measures, are those of domain/paper_tables.json.)
default_shoe: sports
