# Sandal of the paper (Fig. 10 a4): 266.5 mm, 235 g, thick sole, soft elastic strap upper.
name: sandal
description: Strap sandal; most of the mass in the sole, springy straps (over-rolls when it lands on them).
length_mm: 266.5
mass_g: 235.0
default_box: sandal
stable_states: [top, side, bottom]
nominal_size_mm: [266.5, 100, 75]  # what synthetic training scenes draw (length, width, height); see docs/simulator.md
appearance:                        # what the simulated camera draws (docs/simulator.md, "appearance")
  colours_rgb: {upper: [150, 110, 70], sole: [60, 50, 40], lining: [205, 180, 140]}
  toe: round
  heel: flat
  heel_post: false
  sole_band: 0.18
  tread: true
  straps: [0.30, 0.62, 0.76]       # open upper: the footbed shows between straps at these points heel->toe
  side_cue: {inside_arch_rise: 0.22, inside_shade: 0.92, outside_mark_rgb: [215, 190, 60]}
section:
  # The EVA sole's lower edge is chamfered (0.5 x 3 mm): the side state is shallow, so a push from
  # the bottom state sometimes rolls on through the side to the top (the paper's over-roll).
  sole_mm: [[-46.5, 0], [46.5, 0], [47, 3], [47, 30], [-47, 30], [-47, 3]]
  upper_mm: [[-46, 30], [46, 30], [44, 55], [30, 80], [-30, 80], [-44, 55]]
  sole_mass_fraction: 0.7
  mid_height_fraction: 0.75
  corner_radius_mm: 3
material:
  sole: {friction: [0.8, 0.08], elasticity: [0.4, 0.15]}
  upper: {friction: [0.7, 0.08], elasticity: [0.5, 0.1], compliance: [0.5, 0.1]}
handling:
  contact_offset_mm: 10
  placement_error_mm: 5
