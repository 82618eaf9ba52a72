"""Arm motion: UR5 kinematics, IK, straight-line and joint moves, toppra timing."""
