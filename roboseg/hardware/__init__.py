"""Real device drivers behind the Arm / Gripper / Camera interfaces (ur_rtde, Robotiq URCap socket, RealSense)."""
