"""What the ``posetrace`` commands share: argument types (each a usage error in words),
the foreign-skeleton options, and the readers of the files commands name (a prior, a
session)."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

#: The proportions presets' names (core.body.proportions.PRESETS, which loads numpy: the
#: argument parser every command builds does not need it).
PRESET_NAMES = ("adult", "child", "heroic", "chibi")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (frame rates, sizes), else a usage error."""
    v = _number(text)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (a count of workers), else a usage error."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def rest_frame(text: str) -> int | str:
    """argparse type of ``--rest-frame``: a frame number (0 = the first) or ``offsets``."""

    if text == "offsets":
        return text
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a frame number (0 = the first) or 'offsets', got {text!r}"
        ) from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def add_foreign_options(p) -> None:
    """``--map`` and ``--rest-frame``: how a foreign BVH skeleton is read (docs/mocap.md)."""
    p.add_argument(
        "--map",
        metavar="M.json",
        help="joint mapping file for BVH skeletons the naming tables do not know (docs/mocap.md)",
    )
    p.add_argument(
        "--rest-frame",
        type=rest_frame,
        metavar="N",
        help="BVH frame where the figure stands in its T- or A-pose (0 = the first; "
        "'offsets': the skeleton's zero pose); default: found",
    )


def joint_map_of(args):
    """The :class:`core.retarget.schemes.JointMap` of ``--map``, or None."""
    if not getattr(args, "map", None):
        return None
    from core.retarget.schemes import load_joint_map

    return load_joint_map(args.map)


def add_rest_option(p) -> None:
    """``--rest``: the rest pose of the BVH files a command writes (core.retarget.export)."""
    p.add_argument(
        "--rest",
        choices=["cmu", "tpose"],
        default="cmu",
        help="rest pose of the BVH skeleton (the poses are the same): cmu (default: the "
        "character's own, CMU's ASF rest) or tpose (the standard T-pose retargeting tools "
        "expect: legs straight down, the root at hip height over the floor; the window's "
        "default)",
    )


def add_placement_option(p) -> None:
    """``--placement``: where the BVH files of photo poses stand (core.retarget.export)."""
    p.add_argument(
        "--placement",
        choices=["floor", "camera"],
        default="floor",
        help="floor (default): each pose stands on the floor (its lowest point at height 0) "
        "over the origin, as Blender and retargeting tools expect; camera: where the "
        "photo's camera sees it",
    )


def fraction(text: str) -> float:
    """argparse type: a number in [0, 1] (a confidence)."""
    v = _number(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text!r}")
    return v


def person_choice(*words: str):
    """argparse type: one of ``words`` (``largest``, ...) or a person index >= 0."""

    def parse(text: str) -> str | int:
        if text in words:
            return text
        try:
            v = int(text)
        except ValueError:
            said = ", ".join(repr(w) for w in words)
            raise argparse.ArgumentTypeError(
                f"expected {said} or a person index, got {text!r}"
            ) from None
        if v < 0:
            raise argparse.ArgumentTypeError(f"a person index is >= 0, got {v}")
        return v

    return parse


def load_prior_file(path: str | None):
    """The prior a ``--model`` names, or the shipped default prior."""
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    return load_prior(Path(path) if path else resource_path(DEFAULT_PRIOR))


_LOCKS: dict[str, object] = {}  # JSON sessions this process writes: held until it exits


def open_session(path: str, writing: bool):
    """The session a command names. A session store (SQLite) may be written by several
    commands at once (each writes only the photos and fields it changed). A JSON
    session is rewritten whole, so a command that writes one holds it alone (a lock
    file beside it: a second writer is refused instead of one's work being lost), and
    is refused while the window's autosave holds newer work (that would be lost)."""
    from core.annotate.session import Session
    from core.annotate.store import is_store
    from core.errors import SessionError

    if writing and not is_store(path):
        if Session.has_recovery(path):
            raise SessionError(
                f"{path}: {Session.autosave_path(path).name} is newer (unsaved work of the "
                "application): open the session in posetrace to recover it, or delete the "
                "autosave"
            )
        _lock(Path(path))
    return Session.load(path)


def _lock(path: Path) -> None:
    from core.errors import SessionError

    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        return
    lock = path.with_name(path.name + ".lock")
    key = os.path.realpath(lock)
    if key in _LOCKS:
        return
    try:
        f = open(lock, "a+")  # noqa: SIM115 (held open until the process exits)
    except OSError:
        return  # a read-only folder: nobody else can write the session there either
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise SessionError(
            f"{path}: another posetrace command is writing this session (it holds "
            f"{lock.name}): wait for it to finish, or make the session a store "
            "(posetrace session import-json) that several commands can write at once"
        ) from None
    _LOCKS[key] = f
