"""Data package ``trihex.scenes``: the comparison scenes (found through trihex.resources)."""
