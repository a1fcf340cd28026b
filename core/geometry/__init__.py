"""Geometry with no body in it: rotations, pinhole cameras, similarity alignment, pose metrics."""
