# Box of the paper's sandals (Fig. 10 b4). Inner size, lid-free top.
name: sandal
size_mm: [315, 190, 110]
wall_mm: 4
friction: 1.0
elasticity: 0.5
