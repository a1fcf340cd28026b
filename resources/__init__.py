"""Shipped data: the trained default prior, the character, sample photos, icons.

A package only so that the files install with the distribution; locate them with
:func:`core.resources.resource_path`.
"""
