"""Drivers of the real station behind the interfaces of hal/interfaces.py: the UR5e (ur_arm.py, over ur_rtde in
the worker process of ur_link.py / ur_worker.py), the soft gripper on its outputs (ur_gripper.py), the RealSense
D415 (realsense.py), and station.py, which connects and serves them (`cell devices --config`)."""
