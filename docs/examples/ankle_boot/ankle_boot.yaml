# An ankle boot: a fifth shoe type added as data only (docs/new-shoe-type.md). Every key: docs/simulator.md.
name: ankle_boot
description: Lace-up suede ankle boot; tall stiff shaft, lugged rubber sole, heavier than the paper's shoes.
length_mm: 275.0
mass_g: 420.0
default_box: ankle_boot_box.yaml      # a box file beside this one (or a catalogue box name)
stable_states: [top, side, bottom]
nominal_size_mm: [275, 105, 150]      # the whole boot: synthetic training scenes draw it at this size
appearance:
  colours_rgb: {upper: [140, 95, 60], sole: [50, 40, 35], lining: [190, 160, 120]}
  toe: round
  heel: flat
  heel_post: false
  sole_band: 0.2
  tread: true
  collar_opening: [0.18, 0.12, 0.32]
  laces: true
  side_cue: {inside_arch_rise: 0.25, inside_shade: 0.9, outside_mark_rgb: [95, 65, 40]}
section:
  # Seen along heel->toe (y across, z up from the sole), mm: a 30 mm sole under a tall shaft.
  sole_mm: [[-50, 0], [50, 0], [50, 30], [-50, 30]]
  upper_mm: [[-49, 30], [49, 30], [46, 80], [38, 130], [-38, 130], [-46, 80]]
  sole_mass_fraction: 0.45
  mid_height_fraction: 0.65
  corner_radius_mm: 3
material:
  sole: {friction: [0.9, 0.08], elasticity: [0.3, 0.1]}
  upper: {friction: [0.75, 0.08], elasticity: [0.15, 0.05], compliance: [0.2, 0.06]}
handling:
  contact_offset_mm: 10
  placement_error_mm: 6
