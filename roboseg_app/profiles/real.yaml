# The real cell: UR5 over ur-rtde, Robotiq 2F-85, wrist RealSense D435i.
profile: real
