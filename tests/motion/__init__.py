"""Motion tests: the real ur_rtde against fakes/ur."""
