"""The domain layer, at the bottom of every import chain: what a shoe-packing cell is about.

- :mod:`domain.scene`: the scene vocabulary (states, sides, poses, keypoints, combinations);
- :mod:`domain.perceived`: what perception hands the planners (perceived shoes and box);
- :mod:`domain.catalogue`: the shoe and box types as data (physics, appearance, nominal size);
- :mod:`domain.toppling`: the toppling geometry of the paper's eqs. 9-12s and the gripper arc;
- :mod:`domain.motions`: the motion parameters both the planners and the simulator read (push, topple, release gaps);
- :mod:`domain.paper`: the paper's measured tables, one data file.

hal, the simulator, perception and the skills all import it; it imports none of them, so the
simulator reuses this geometry instead of copying a skill's.
"""
