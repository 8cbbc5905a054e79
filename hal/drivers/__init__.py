"""Drivers of the real station, behind the interfaces of hal/interfaces.py: so far the RealSense D415 (realsense.py)."""
