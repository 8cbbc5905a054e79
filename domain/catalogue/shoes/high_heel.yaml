# High-heeled shoe of the paper (Fig. 10 a2): 255 mm, 255 g.
# The section is the silhouette seen along heel->toe as it acts in roll. Standing (top state) the
# pump rests on its heel tip and the forefoot: at the centre of mass that support is only 50 mm
# wide (the "sole" part below z = 7 mm), while the mass sits high (heel cup, heel column, raised
# shank: centre of mass 48 mm up, sole_mass_fraction 0.25), so the top state tips over at 28 deg
# (sports 52, leather 57). The silhouette widens straight from the support edge to the full width
# at z = 15 mm: no stable tilted state between top and side. Lying on its side the shoe rests on
# the long flat side (15..92 mm) with the centre of mass 37 mm up: the paper's most stable state
# ("largest support surface and lowest centre of gravity"); toppling it to the top lifts the
# centre of mass by 17 mm (sports 15, leather 11, sandal 7) about the side's lower edge, 15 mm
# inside the sole plane the rotation action turns about, right beside its contact point: unless
# the fingertip lands on the flat side face it slides off that edge (docs/simulator.md).
name: high_heel
description: Pump with an 8 cm heel; narrow heel-tip + forefoot support, no stable bottom state, very stable side state.
length_mm: 255.0
mass_g: 255.0
default_box: high_heel
stable_states: [top, side]
nominal_size_mm: [255, 80, 130]    # what synthetic training scenes draw (length, width, height); see docs/simulator.md
appearance:                        # what the simulated camera draws (docs/simulator.md, "appearance")
  colours_rgb: {upper: [20, 20, 25], sole: [120, 30, 30], lining: [200, 170, 150]}
  toe: pointed
  heel: raised
  heel_post: true
  sole_band: 0.14
  tread: true
  collar_opening: [0.30, 0.25, 0.32]
  laces: false
  # both profiles show the raised heel's arch: only a faint shade tells inside from outside (as in the paper)
  side_cue: {inside_arch_rise: 0.0, inside_shade: 0.80}
section:
  sole_mm: [[-25, 0], [25, 0], [30.6, 7], [-30.6, 7]]
  upper_mm: [[-30.6, 7], [30.6, 7], [37, 15], [37, 92], [31, 110], [16, 121], [0, 125], [-16, 121], [-31, 110], [-37, 92], [-37, 15]]
  sole_mass_fraction: 0.25
  mid_height_fraction: 0.55
  corner_radius_mm: 2
material:
  sole: {friction: [0.6, 0.06], elasticity: [0.2, 0.05]}
  upper: {friction: [0.5, 0.06], elasticity: [0.15, 0.05], compliance: [0.1, 0.04]}
handling:
  contact_offset_mm: 10
  placement_error_mm: 4
