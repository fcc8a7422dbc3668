"""A fake UR controller (CB3 or e-Series) that the unmodified ``ur_rtde`` drives: ``python -m fakes.ur``."""
