"""EKF state estimation."""
