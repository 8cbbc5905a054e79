# Leather shoe of the paper (Fig. 10 a3): 290 mm, 398 g, heavy leather sole, stiff rounded upper.
name: leather
description: Oxford with a stiff, rounded, reflective upper (no stable bottom state).
length_mm: 290.0
mass_g: 398.0
default_box: leather
stable_states: [top, side]
nominal_size_mm: [290, 105, 115]   # what synthetic training scenes draw (length, width, height); see docs/simulator.md
appearance:                        # what the simulated camera draws (docs/simulator.md, "appearance")
  colours_rgb: {upper: [90, 55, 30], sole: [45, 35, 30], lining: [150, 110, 80]}
  toe: round
  heel: flat
  heel_post: false
  sole_band: 0.24
  tread: true
  collar_opening: [0.20, 0.10, 0.28]
  laces: false
  side_cue: {inside_arch_rise: 0.28, inside_shade: 0.92, outside_mark_rgb: [165, 120, 70]}
section:
  sole_mm: [[-52, 0], [52, 0], [52, 22], [-52, 22]]
  upper_mm: [[-52, 22], [52, 22], [50, 55], [42, 84], [28, 104], [0, 116], [-28, 104], [-42, 84], [-50, 55]]
  sole_mass_fraction: 0.55
  mid_height_fraction: 0.75
  corner_radius_mm: 3
material:
  sole: {friction: [0.6, 0.06], elasticity: [0.35, 0.08]}
  # Polished (reflective) leather: the silicone fingertip slips on it (top -> side fails 3/10).
  upper: {friction: [0.32, 0.06], elasticity: [0.3, 0.06], compliance: [0.1, 0.04]}
handling:
  contact_offset_mm: 10
  placement_error_mm: 5
