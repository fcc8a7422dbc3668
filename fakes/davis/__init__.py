"""Simulated DAVIS346: scene renderer, event sensor model, DV network stream server, AEDAT4 writer.

Contract: ``docs/simulator-api.md``. ``fakes`` may import ``cellctl``; never the reverse.
"""
