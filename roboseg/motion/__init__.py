"""Joint trajectories (Ruckig), collision checking, grasp motions, execution and safety."""
