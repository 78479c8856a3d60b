"""Whole-body kinematics with Pinocchio: inverse kinematics tasks, COM and frames."""
