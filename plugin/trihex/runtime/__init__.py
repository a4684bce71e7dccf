"""Runtime: the tiling, offset tables and uniform / adaptive sampling (numpy)."""
