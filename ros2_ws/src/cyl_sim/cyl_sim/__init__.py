"""Cylindrical manipulator simulation: ROS-free core (model, integrator, trajectories, scenarios) and node shells."""
