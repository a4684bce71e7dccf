"""Data package ``trihex.tables``: the committed tables (found through trihex.resources)."""
