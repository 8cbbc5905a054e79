# Packing tree of the ankle boots: the shared structure, this type's parameters. Format: docs/trees.md.
version: 1
shoe_type: ankle_boot            # the shoe file's name
description: pack a pair of ankle boots
include: [../../../trees/data/packing.yaml]   # the shipped shared library, relative to this file
params:
  use_contact: true
  contact_offset_m: 0.0125
  grip_pressure: 0.9          # a heavier, stiffer shoe
  speed_scale: 1.0
  reorient_shoe: nearest_box
  preferred_side: outside
  side_topple: auto           # chosen by the section perception measures
  max_retries_per_step: 2
  max_retries_per_pair: 4
  max_steps_per_pair: 12
  max_perception_failures: 2
root: {subtree: pack_pair}
