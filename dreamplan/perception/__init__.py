"""Perception from what the robot sees: where each block is, read from one RGB-D
observation and the camera's calibration (blocks), and whether a step did what it
should (monitor). Nothing here reads the simulator's object poses."""
