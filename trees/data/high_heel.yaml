# Packing tree and parameters for the paper's high heel shoes. Format: docs/trees.md.
# side+side-same: side_topple: slender makes topple_side use the slender rotation (contact 80 mm in on
# the flat side face, pressed 20 mm, overshoot 1.2; docs/skills.md): the paper's rotation tips a high
# heel to its top about 1 time in 10, this one about 4 in 5 in the simulator. `auto` would choose the
# same from the perceived section (across / up >= 1.4); the file says it so a mis-measured section
# cannot switch it back to the paper's.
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
  side_topple: slender        # side->top rotation: slender (onto the flat face, deeper, further)
  max_retries_per_step: 3
  max_retries_per_pair: 6
  max_steps_per_pair: 16
  max_perception_failures: 2
root: {subtree: pack_pair}
