# Box of the paper's high-heeled shoes (Fig. 10 b2). Inner size, lid-free top.
name: high_heel
size_mm: [300, 180, 90]
wall_mm: 4
friction: 1.0
elasticity: 0.5
