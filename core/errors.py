"""One error type per area; every message names the file, line or field at fault.

The GUI catches :class:`PosetraceError` and shows its message while keeping the
user's work; the CLI prints it and exits with status 2.
"""

from __future__ import annotations


class PosetraceError(Exception):
    """Base of every error caused by input the user gave us."""


class MocapFormatError(PosetraceError):
    """A motion-capture file (ASF, AMC, BVH, archive) that cannot be read.

    ``source`` is the file (or ``archive:member``) and ``line`` the 1-based line
    number where the problem was found, when known.
    """

    def __init__(self, message: str, source: str | None = None, line: int | None = None):
        self.source = source
        self.line = line
        self.reason = message
        where = ""
        if source is not None:
            where = f"{source}"
            if line is not None:
                where += f":{line}"
            where += ": "
        super().__init__(where + message)


class DatasetError(PosetraceError):
    """A pose database (``poses.npz``) or a data folder that cannot be used."""


class PriorError(PosetraceError):
    """Bad training data or query poses for a prior (NaN, wrong dimension, too few poses)."""


class ModelFormatError(PosetraceError):
    """A model file of the wrong version, with a missing or inconsistent array."""


class CameraError(PosetraceError):
    """An unusable camera (non-positive focal length, empty image, point behind the camera)."""


class ConstraintError(PosetraceError):
    """A constraint that cannot be used: names the constraint and the field."""


class SketchError(PosetraceError):
    """A stroke that cannot be turned into constraints, with the reason."""


class SessionError(PosetraceError):
    """A session file that cannot be loaded or saved."""


class ImageError(PosetraceError):
    """A photo that cannot be read: not a file, too large, or not an image."""
