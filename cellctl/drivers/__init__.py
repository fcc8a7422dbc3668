"""One driver per device, each behind a small typed interface (see :mod:`.base`)."""
