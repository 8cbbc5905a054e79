"""Motion primitives as planners and the one registry of skills (skills.registry): IK (pinocchio), jerk-limited trajectories (ruckig), checks, executor."""
