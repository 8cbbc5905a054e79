# Sports shoe of the paper (Fig. 10 a1): 281 mm, 245 g, rubber sole, padded fabric upper.
name: sports
description: Running shoe, flat collar top, springy rubber sole (bounces in a contact drop).
length_mm: 281.0
mass_g: 245.0
default_box: sports
stable_states: [top, side, bottom]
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
