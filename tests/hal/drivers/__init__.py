"""Tests of the real-station drivers against the real client libraries (pyrealsense2, ur_rtde)."""
