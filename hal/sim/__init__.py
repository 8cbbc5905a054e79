"""Simulated station: pymunk cross-section physics, the 3D cell world, simulated devices, the RGB-D renderer, and the sim-only control (world reset, ground truth) and fault actuation they serve."""
