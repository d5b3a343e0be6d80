"""Perception: camera image -> ordered cable centreline (2-D and 3-D)."""
