# Box of the paper's leather shoes (Fig. 10 b3). Inner size, lid-free top.
name: leather
size_mm: [330, 205, 115]
wall_mm: 4
friction: 1.0
elasticity: 0.5
