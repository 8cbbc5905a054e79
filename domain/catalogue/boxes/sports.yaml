# Box of the paper's sports shoes (Fig. 10 b1). Inner size, lid-free top.
name: sports
size_mm: [300, 220, 110]
wall_mm: 4
friction: 1.0
elasticity: 0.5
