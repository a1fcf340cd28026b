"""Where the shipped data lives (``resources/`` at the top of the distribution)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

DEFAULT_PRIOR = "default_prior.npz"
CHARACTER = "character.json"


def resource_path(name: str) -> Path:
    """Path of a shipped resource file (it may not exist yet in a fresh checkout)."""
    return Path(str(files("resources").joinpath(name)))
