"""Fast file-backed recorders for Lava runs (see :mod:`.process`); importing them imports Lava."""
