"""Where posetrace's files are: the shipped resources, and the raw data that is not.

Shipped (``resources/`` at the top of the distribution): the character, the default
prior, the proportion spread, the sample photo, icons: :func:`resource_path`.

Not shipped (too large, and licensed apart): the raw CMU motion capture, the labelled
photos and the bad-input cases, found by :func:`data_dir`, the one place that says
where they are.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

DEFAULT_PRIOR = "default_prior.npz"
CHARACTER = "character.json"
#: The environment variable naming the raw data folder.
DATA_ENV = "POSETRACE_DATA"


def resource_path(name: str) -> Path:
    """Path of a shipped resource file (it may not exist yet in a fresh checkout)."""
    return Path(str(files("resources").joinpath(name)))


def data_dir(part: str | None = None) -> Path:
    """The raw data folder: ``$POSETRACE_DATA``, else ``../shared/data`` next to the
    repository; ``part`` is one of its folders (``"cmu"``: the CMU motion capture,
    ``"photos"``: the labelled photos, ``"bad-inputs"``). It may not exist (a fresh
    clone has none): callers check, and say which path they looked at."""
    env = os.environ.get(DATA_ENV)
    root = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"
    return root / part if part else root
