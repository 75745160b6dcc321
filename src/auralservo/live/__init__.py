"""The live robot: capture, the live world for the loop driver, safety, outputs and logs.

Nothing here imports rclpy at import time; the ROS 2 output loads it when chosen.
"""
