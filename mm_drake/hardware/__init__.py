"""Sensor and actuator hardware of the control system (paper §2.0) as Drake systems."""
