"""Simulated mandrel/clamp unit: a CANopen (CiA 301/402) node behind a socketcand server: ``python -m fakes.mandrel``."""
