"""Simulated drill unit (spindle + feed axis) on Modbus RTU over a pty: ``python -m fakes.drill``."""
