# Sports shoe of the paper (Fig. 10 a1): 281 mm, 245 g, rubber sole, padded fabric upper.
name: sports
description: Running shoe, flat collar top, springy rubber sole (bounces in a contact drop).
length_mm: 281.0
mass_g: 245.0
default_box: sports
stable_states: [top, side, bottom]
nominal_size_mm: [281, 105, 125]   # what synthetic training scenes draw (length, width, height); see docs/simulator.md
appearance:                        # what the simulated camera draws (docs/simulator.md, "appearance")
  colours_rgb: {upper: [200, 60, 50], sole: [235, 235, 230], lining: [40, 40, 45]}
  toe: round
  heel: flat
  heel_post: false
  sole_band: 0.24
  tread: true
  collar_opening: [0.20, 0.11, 0.30]
  laces: true
  side_cue: {inside_arch_rise: 0.30, inside_shade: 0.92, outside_mark_rgb: [245, 245, 240]}
section:
  # Silhouette seen along heel->toe, shoe frame (y across, z up from the sole), mm; convex parts.
  sole_mm: [[-50, 0], [50, 0], [50, 28], [-50, 28]]
  upper_mm: [[-49, 28], [49, 28], [45, 72], [30, 108], [-30, 108], [-45, 72]]
  sole_mass_fraction: 0.5
  mid_height_fraction: 0.7
  corner_radius_mm: 3
material:
  sole: {friction: [0.9, 0.08], elasticity: [0.35, 0.15]}
  upper: {friction: [0.7, 0.08], elasticity: [0.2, 0.05], compliance: [0.3, 0.08]}
handling:
  contact_offset_mm: 10
  placement_error_mm: 8
