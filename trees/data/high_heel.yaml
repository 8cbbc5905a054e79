# Packing tree and parameters for the paper's high heel shoes. Format: docs/trees.md.
# side+side-same: topple_side commands the slender rotation for this section by itself
# (skills.topple.side_defaults, docs/skills.md); the tree file has no topple parameters.
version: 1
shoe_type: high_heel
description: pack a pair of high heel shoes
include: [packing.yaml]
params:
  use_contact: true           # second top shoe by contact with the box edge (--no-contact: false)
  contact_offset_m: 0.020     # shoe midline to box edge for the contact drop
  grip_pressure: 0.7          # soft gripper supply fraction
  speed_scale: 1.0            # fraction of the robot's speed/acceleration limits
  reorient_shoe: nearest_box   # which shoe to reorient or place first when either would do
  preferred_side: outside     # visible side a free push/topple aims for
  max_retries_per_step: 3
  max_retries_per_pair: 6
  max_steps_per_pair: 16
  max_perception_failures: 2
root: {subtree: pack_pair}
