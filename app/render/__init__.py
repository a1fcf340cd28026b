"""Offscreen rendering with pyrender (no Qt): the mannequin, the 3D view's frames, sample photos."""
