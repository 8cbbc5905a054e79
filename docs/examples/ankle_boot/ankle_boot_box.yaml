# The ankle boots' box: inner size (long side first), lid-free. Keys: docs/simulator.md.
name: ankle_boot_box
size_mm: [320, 240, 130]
wall_mm: 4
friction: 1.0
elasticity: 0.5
