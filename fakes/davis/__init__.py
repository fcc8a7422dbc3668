"""Simulated DAVIS346: scene renderer, event sensor model, DV network stream server, AEDAT4 writer.

Contract: ``docs/helpers/SIM_CONTRACT.md``. ``fakes`` may import ``cellctl``; never the reverse.
"""
