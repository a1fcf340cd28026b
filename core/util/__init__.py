"""Plumbing every area shares: atomic file writes and checked JSON (format, version), checked
.npz reading, checked values with messages that name where, a minimal signal."""
