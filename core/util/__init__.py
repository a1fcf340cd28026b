"""Plumbing every area shares: atomic file writes, checked .npz reading, a minimal signal."""
