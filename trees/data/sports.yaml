# Packing tree and parameters for the paper's sports shoes. Format: docs/trees.md.
version: 1
shoe_type: sports
description: pack a pair of sports shoes
include: [packing.yaml]
params:
  use_contact: true           # second top shoe by contact with the box edge (--no-contact: false)
  contact_offset_m: 0.0125    # shoe midline to box edge for the contact drop (window: docs/trees.md)
  grip_pressure: 0.8          # soft gripper supply fraction
  speed_scale: 1.0            # fraction of the robot's speed/acceleration limits
  reorient_shoe: nearest_box   # which shoe to reorient or place first when either would do
  preferred_side: outside     # visible side a free push/topple aims for
  side_topple: paper          # side->top rotation: the paper's (auto: chosen by the section)
  max_retries_per_step: 2
  max_retries_per_pair: 4
  max_steps_per_pair: 12
  max_perception_failures: 2
root: {subtree: pack_pair}
