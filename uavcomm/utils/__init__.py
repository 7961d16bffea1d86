"""Small helpers shared by the entry points (checkpoints, config flattening)."""
