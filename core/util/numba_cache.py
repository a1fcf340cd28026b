"""Where numba keeps the compiled kernels, made to work for any user.

The kernels are compiled with ``cache=True``: numba writes them next to the source
(the install's ``__pycache__``) or in the user's cache folder (``~/.cache/numba``).
Run as a user who can write neither (``docker run --user N``, a service account, a
system install), numba refuses the kernels at import (``RuntimeError: cannot cache
function '_rod': no locator available``) and every command that loads the kinematics
failed. :func:`ensure_numba_cache`, called before any kernel is defined, points numba
at the user's own folder in the system's temporary folder then (``posetrace-numba-UID``,
mode 0700, kept so the next run loads the kernels instead of compiling them again; a
fresh one per process if that name is taken by someone else); a folder the user chose
(``NUMBA_CACHE_DIR``) is left alone.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import stat
import tempfile
from pathlib import Path

_CHOSEN: str | None = None


def _writable(folder: Path) -> bool:
    """Whether a cache can live in ``folder`` (made if missing), as numba checks it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        return False
    return True


def _user_cache() -> Path:
    try:
        from numba.misc.appdirs import AppDirs

        return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)
    except Exception:  # pragma: no cover - numba's layout changed: its usual place
        return Path.home() / ".cache" / "numba"


def _temporary_cache() -> str:
    """The user's own cache folder under the temporary folder, or a fresh one (removed at
    exit) when that name is not a folder of this user's that only they can write."""
    getuid = getattr(os, "getuid", None)
    if getuid is not None:
        mine = Path(tempfile.gettempdir()) / f"posetrace-numba-{getuid()}"
        with contextlib.suppress(OSError):
            mine.mkdir(mode=0o700, exist_ok=True)
            st = os.lstat(mine)
            if (
                stat.S_ISDIR(st.st_mode)
                and st.st_uid == getuid()
                and not st.st_mode & 0o022
                and _writable(mine)
            ):
                return str(mine)
    fresh = tempfile.mkdtemp(prefix="posetrace-numba-")
    atexit.register(shutil.rmtree, fresh, True)
    return fresh


def ensure_numba_cache(source: str | os.PathLike) -> str | None:
    """Make sure numba can cache the kernels of the module file ``source``: when neither
    its ``__pycache__`` nor the user's cache folder is writable (and the user named
    none), use a temporary folder for this process. Returns that folder, or None when
    numba's own places do."""
    global _CHOSEN
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    if _CHOSEN is None:
        here = Path(source).resolve().parent / "__pycache__"
        if _writable(here) or _writable(_user_cache()):
            return None
        _CHOSEN = _temporary_cache()
    os.environ["NUMBA_CACHE_DIR"] = _CHOSEN
    with contextlib.suppress(ImportError):  # numba read its settings already: tell it too
        from numba.core import config

        config.CACHE_DIR = _CHOSEN
    return _CHOSEN


def kernel_cache_folder(source: str | os.PathLike) -> str:
    """Where the ahead-of-time kernels of the module file ``source`` live
    (:mod:`core.util.aot`): the folder the user named (``NUMBA_CACHE_DIR``), else the
    module's ``__pycache__``, else the user's cache folder (``~/.cache/posetrace``),
    else the user's own temporary folder, the places numba's kernels take. Found
    without importing numba."""
    named = os.environ.get("NUMBA_CACHE_DIR")
    if named and _writable(Path(named)):
        return named
    here = Path(source).resolve().parent / "__pycache__"
    if _writable(here):
        return str(here)
    home = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    mine = Path(home) / "posetrace"
    if _writable(mine):
        return str(mine)
    global _CHOSEN
    if _CHOSEN is None:
        _CHOSEN = _temporary_cache()
    return _CHOSEN
