"""Cascaded flight controller and mission state machine."""
