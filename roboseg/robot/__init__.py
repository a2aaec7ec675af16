"""UR5 kinematics (Pinocchio) and robot description helpers."""
