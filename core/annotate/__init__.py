"""Annotation models with no Qt: posing one photo (the window's model) and batch sessions."""
