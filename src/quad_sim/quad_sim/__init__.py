"""Simulated quadcopter dynamics, sensors and lidar."""
