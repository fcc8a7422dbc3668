"""Perception: pure computation on events, frames and poses (numpy/scipy/numba; no I/O, no drivers)."""
