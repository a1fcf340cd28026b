"""Batch annotation sessions: many photos, one constraint set and one pose each.

A :class:`Session` is a plain document (no Qt) the application and the
``posetrace session`` commands share. Every item is a photo with its constraint
set (the ``ConstraintSet.to_dict()`` form, cameras included: each photo gets the
default camera :func:`core.annotate.posing.default_camera` of its size under the name
``"photo"``), the solved pose (or none), a status and a note.

File format (schema version 2; every field validated on load, errors name the file
and the field, e.g. ``s.json: items[3].pose: expected 44 numbers, got 12``)::

    {"format": "posetrace-session", "version": 2, "current": 0,
     "proportions": {"preset": "chibi", "fit": true, "scales": {}},
     "items": [{"image": "photos/a.jpg", "status": "todo", "note": "",
                "pose": null, "constraints": {"format": "posetrace-constraints", ...}}]}

Each photo's figure (preset, scales, Fit proportions) is in its constraint set
(``constraints.proportions``; the pose is of that figure); the optional top-level
``proportions`` is the session's default, given to photos added later. Version 1 files
(no proportions) load as they are.

Image paths are stored relative to the session file's folder when the image is
inside it (a session folder can be moved or shared whole), absolute otherwise; a
missing image is not a load error (photos move, annotations must never be lost):
:meth:`Session.missing_images` reports it.

Saves are atomic (:func:`core.util.fileio.atomic_write_text`). :meth:`Session.autosave`
writes the sibling ``NAME.autosave`` (e.g. ``s.json.autosave``); after a crash
:meth:`Session.has_recovery` says whether it is newer than the session file and
:meth:`Session.recover` loads it. Work the user discards (Discard on closing, No to
recovering it) takes its autosave with it (:meth:`Session.discard_autosave`,
:meth:`Session.drop_recovery`); only a crash leaves one behind.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from core.body.proportions import Proportions
from core.errors import ConstraintError, PosetraceError, SessionError
from core.limits import (
    MAX_NAME_BYTES,
    MAX_PATH_CHARS,
    MAX_POSE_VALUE,
    MAX_SESSION_ITEMS,
)
from core.util.checks import short
from core.util.events import Signal
from core.util.fileio import check_format

FORMAT = "posetrace-session"
FORMAT_VERSION = 2
#: Versions this posetrace reads (2 added the session default ``proportions``).
READ_VERSIONS = (1, 2)
STATUSES = ("todo", "posed", "skipped")
AUTOSAVE_SUFFIX = ".autosave"
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")

_ITEM_FIELDS = {"image", "constraints", "pose", "status", "note"}
_TOP_FIELDS = {"format", "version", "current", "items", "proportions"}


@dataclass
class SessionItem:
    """One photo of a session (see the module doc for the meaning of each field)."""

    image: str  # as written in the file: relative paths resolve against the session folder
    constraints: dict  # ConstraintSet.to_dict() form, cameras included
    pose: list[float] | None = None  # solved pose vector (ch.n_pose numbers)
    status: str = "todo"  # "todo" | "posed" | "skipped"
    note: str = ""

    def to_dict(self) -> dict:
        return {
            "image": self.image,
            "status": self.status,
            "note": self.note,
            "pose": None if self.pose is None else [float(v) for v in self.pose],
            "constraints": self.constraints,
        }


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """``(width, height)`` of an image file as it is seen (EXIF orientation applied, as
    viewers and detectors do: a phone photo stored sideways is the size it is seen at);
    :class:`SessionError` naming the file when it is missing, not a regular file, not an
    image, or larger than :data:`core.limits.MAX_IMAGE_PIXELS` (checked from the header
    before decoding: :func:`core.photo.images.read_image`)."""
    from core.errors import ImageError
    from core.photo.images import read_image

    try:
        img = read_image(path)
    except ImageError as exc:
        raise SessionError(str(exc)) from None
    return int(img.shape[1]), int(img.shape[0])


def image_files(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Expand folders to the images directly inside them (sorted by name, extensions in
    :data:`IMAGE_EXTENSIONS`); files are kept as given, in order."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(
                sorted(
                    (
                        f
                        for f in p.iterdir()
                        if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS
                    ),
                    key=lambda f: f.name,
                )
            )
        else:
            out.append(p)
    return out


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):  # e.g. a name too long for this file system
        return False


def _same_file_key(p: Path) -> str:
    return os.path.normcase(os.path.realpath(p))


class Session:
    """A batch of photos to pose. A plain model: every change goes through a method that
    validates it, marks the session dirty and emits ``changed(kind, index)`` with kind
    one of ``added``, ``removed``, ``moved`` (index: the new position), ``selected``,
    ``updated``, ``saved`` and ``proportions`` (the default figure; index ``None``).

    ``character`` validates constraints and poses (default: the shipped character).
    Selecting an item (``select``) changes ``current`` without making the session
    dirty: browsing is not an edit, but the next save remembers where the user was.
    """

    format = FORMAT
    version = FORMAT_VERSION

    def __init__(self, character=None) -> None:
        if character is None:
            from core.body.skeleton import default_character

            character = default_character()
        self.character = character
        self.items: list[SessionItem] = []
        self.current = 0
        #: the figure new photos get (None: no proportions, the standard character)
        self.proportions: Proportions | None = None
        self.path: Path | None = None
        self.changed = Signal()
        self._revision = 0  # bumped on every edit
        self._saved_revision = 0
        self._autosaved_revision = 0
        self._owns_autosave = False  # the autosave file holds this object's work

    # --- state ----------------------------------------------------------------------
    @classmethod
    def new(cls, character=None) -> Session:
        """An empty, unsaved session."""
        return cls(character)

    def mark_saved(self) -> None:
        """Count the session's state as saved (nothing to ask at exit), e.g. when a
        throwaway session (a benchmark's) is dropped."""
        self._saved_revision = self._revision

    @property
    def dirty(self) -> bool:
        """Edits not yet written to :attr:`path` (by :meth:`save`)."""
        return self._revision != self._saved_revision

    def __len__(self) -> int:
        return len(self.items)

    def _edit(self, kind: str, index: int | None) -> None:
        self._revision += 1
        self.changed.emit(kind, index)

    def _check_index(self, i: int) -> int:
        if isinstance(i, bool) or not isinstance(i, int):
            raise SessionError(f"item index must be an integer, got {i!r}")
        n = len(self.items)
        if not -n <= i < n:
            raise SessionError(f"no item {i}: the session has {n} item(s)")
        return i % n

    # --- images -----------------------------------------------------------------------
    def add_images(
        self,
        paths: Iterable[str | os.PathLike],
        skipped: list[tuple[Path, str]] | None = None,
    ) -> list[int]:
        """Add photos (folders expand to the images inside them, see :func:`image_files`).

        Each image's size is read with OpenCV to make its default ``"photo"`` camera.
        All or nothing: an unreadable image raises :class:`SessionError` naming the file
        and nothing is added, unless a ``skipped`` list is given: then the readable
        images are added and each unreadable one is appended to it as ``(path,
        reason)`` (the window opens the good photos of a mixed selection and lists the
        rest).  A photo already in the session (the same file, however spelled) or
        given twice is **skipped**, not added again: the returned indices are those of
        the items actually added, in order.
        """
        from core.annotate.posing import default_camera
        from core.solve.constraints import ConstraintSet

        seen = {_same_file_key(self.resolve_image(i)) for i in range(len(self.items))}
        new: list[SessionItem] = []
        for p in image_files(paths):
            key = _same_file_key(p)
            if key in seen:
                continue
            if skipped is None:
                w, h = image_size(p)
            else:
                try:
                    w, h = image_size(p)
                except PosetraceError as exc:
                    skipped.append((p, _reason(exc, p)))
                    continue
            seen.add(key)
            cs = ConstraintSet(
                self.character, cameras={"photo": default_camera(self.character, w, h)}
            )
            cs.proportions = self.proportions
            new.append(SessionItem(image=str(Path(os.path.abspath(p))), constraints=cs.to_dict()))
        out = []
        for item in new:
            self.items.append(item)
            out.append(len(self.items) - 1)
            self._edit("added", out[-1])
        return out

    def resolve_image(self, i: int) -> Path:
        """The image file of item ``i``: a relative path resolves against the session
        file's folder (the working folder while the session has never been saved)."""
        p = Path(self.items[self._check_index(i)].image)
        if p.is_absolute():
            return p
        base = self.path.parent if self.path is not None else Path.cwd()
        return Path(os.path.abspath(base / p))

    def relocate(self, i: int, path: str | os.PathLike) -> SessionItem:
        """Point item ``i`` at its photo's new place (the photo moved): its clicks and
        pose are kept.  The new file must be an image of the size the clicks were made
        on, else :class:`SessionError` says so and nothing changes."""
        i = self._check_index(i)
        p = Path(path)
        w, h = image_size(p)
        cam = self.items[i].constraints.get("cameras", {}).get("photo", {})
        size = (cam.get("width"), cam.get("height"))
        if None not in size and (w, h) != size:
            raise SessionError(
                f"{p}: the image is {w}x{h}; item {i}'s clicks were made on a "
                f"{size[0]}x{size[1]} photo (they would not land where they were made)"
            )
        key = _same_file_key(p)
        for k in range(len(self.items)):
            if k != i and _same_file_key(self.resolve_image(k)) == key:
                raise SessionError(f"{p}: already in the session as item {k}")
        self.items[i].image = str(Path(os.path.abspath(p)))
        self._edit("updated", i)
        return self.items[i]

    def missing_images(self) -> list[int]:
        """Indices of the items whose image file does not exist (moved or deleted)."""
        return [i for i in range(len(self.items)) if not _is_file(self.resolve_image(i))]

    # --- edits ------------------------------------------------------------------------
    def remove(self, i: int) -> SessionItem:
        i = self._check_index(i)
        item = self.items.pop(i)
        if self.current > i or self.current >= len(self.items):
            self.current = max(0, self.current - 1)
        self._edit("removed", i)
        return item

    def move(self, i: int, j: int) -> None:
        """Move item ``i`` to position ``j`` (the current item stays current)."""
        i, j = self._check_index(i), self._check_index(j)
        if i == j:
            return
        cur = self.items[self.current] if self.items else None
        self.items.insert(j, self.items.pop(i))
        if cur is not None:
            self.current = next(k for k, it in enumerate(self.items) if it is cur)
        self._edit("moved", j)

    def select(self, i: int) -> None:
        """Make item ``i`` current (not an edit: the session does not become dirty)."""
        self.current = self._check_index(i)
        self.changed.emit("selected", self.current)

    def next_todo(self, after: int | None = None) -> int | None:
        """Index of the next item still to pose after ``after`` (default: the current
        one), wrapping around; ``None`` when every item is posed or skipped."""
        n = len(self.items)
        start = self.current if after is None else after
        for k in range(1, n + 1):
            i = (start + k) % n
            if self.items[i].status == "todo":
                return i
        return None

    def update_item(self, i: int, **fields: Any) -> SessionItem:
        """Change ``constraints`` (a dict in the ``ConstraintSet.to_dict()`` form or a
        :class:`ConstraintSet`), ``pose`` (``ch.n_pose`` finite numbers or ``None``),
        ``status`` (one of :data:`STATUSES`; ``"posed"`` needs a pose) and/or ``note``.
        Everything is validated first: a bad value raises :class:`SessionError` naming
        the item and the field and leaves the item as it was."""
        i = self._check_index(i)
        unknown = set(fields) - (_ITEM_FIELDS - {"image"})
        if unknown:
            raise SessionError(f"items[{i}]: cannot set field(s) {', '.join(sorted(unknown))}")
        item = self.items[i]
        where = f"items[{i}]"
        new = dict(item.to_dict())
        if "constraints" in fields:
            c = fields["constraints"]
            new["constraints"] = self._checked_constraints(
                c.to_dict() if hasattr(c, "to_dict") else c, f"{where}.constraints"
            )
        if "pose" in fields:
            new["pose"] = self._checked_pose(fields["pose"], f"{where}.pose")
        if "status" in fields:
            new["status"] = _checked_status(fields["status"], f"{where}.status")
        if "note" in fields:
            new["note"] = _checked_note(fields["note"], f"{where}.note")
        if new["status"] == "posed" and new["pose"] is None:
            raise SessionError(f"{where}.status: 'posed' needs a pose")
        item.constraints, item.pose = new["constraints"], new["pose"]
        item.status, item.note = new["status"], new["note"]
        self._edit("updated", i)
        return item

    def constraint_set(self, i: int, ch=None):
        """A live :class:`ConstraintSet` of item ``i`` (a copy: store edits back with
        ``update_item(i, constraints=cset)``)."""
        from core.solve.constraints import ConstraintSet

        i = self._check_index(i)
        try:
            return ConstraintSet.from_dict(
                self.items[i].constraints, ch or self.character, f"items[{i}].constraints"
            )
        except ConstraintError as exc:
            raise SessionError(str(exc)) from None

    def set_default_proportions(self, p: Proportions | None) -> None:
        """The figure photos added from now on get (a preset, Fit proportions)."""
        if p is not None and not isinstance(p, Proportions):
            raise SessionError("proportions: expected Proportions or None")
        self.proportions = p
        self._edit("proportions", None)

    def figure(self, i: int):
        """The character of item ``i``'s figure (scaled by its proportions)."""
        from core.body.proportions import scaled_character

        p = self.item_proportions(i)
        return scaled_character(self.character, p) if p is not None else self.character

    def item_proportions(self, i: int) -> Proportions | None:
        d = self.items[self._check_index(i)].constraints.get("proportions")
        where = f"items[{i}].constraints.proportions"
        return None if d is None else Proportions.from_dict(d, where)

    def set_result(self, i: int, result: Any, status: str = "posed") -> SessionItem:
        """Store a solve's pose on item ``i`` with the proportions it is for (fitted
        ones when the photo fits them; its Fit proportions choice stays)."""
        i = self._check_index(i)
        cons = dict(self.items[i].constraints)
        p = getattr(result, "proportions", None)
        mine = self.item_proportions(i)
        if p is not None and mine is not None:
            cons["proportions"] = p.with_fit(mine.fit).to_dict()
        return self.update_item(
            i, constraints=cons, pose=[float(v) for v in result.x], status=status
        )

    def solvable(self, only_todo: bool = False) -> list[int]:
        """Items a batch solve works on: not skipped, with an enabled constraint or a
        sketch (hand-written strokes get their constraints when solved); ``only_todo``
        leaves posed items alone.  ``posetrace session solve`` and the window's Solve
        all photos both ask this."""
        return [
            i
            for i, it in enumerate(self.items)
            if it.status != "skipped"
            and not (only_todo and it.status == "posed")
            and (
                any(c.get("enabled", True) for c in it.constraints.get("constraints", []))
                or bool(it.constraints.get("sketches"))
            )
        ]

    def export_bvhs(
        self,
        folder: str | os.PathLike,
        unit: str = "cm",
        progress: Callable[[], Any] | None = None,
        proportions: str = "figure",
        rest: str = "tpose",
        placement: str = "floor",
    ) -> list[Path]:
        """One BVH per posed photo, named after the image (clashes get ``-2``, ``-3``);
        returns the files written (each atomically).  Headless batch export: the
        window's File menu and ``posetrace session export`` both call this. ``rest``: the
        BVH skeleton's rest pose (:func:`core.retarget.export.write_character_bvh`); each on its
        photo's figure (its scaled OFFSETs), or the standard character with
        ``proportions="standard"``; each pose on the floor over the origin, or where its
        photo's camera sees it with ``placement="camera"``."""
        import numpy as np

        from core.retarget.export import write_character_bvh

        posed = [
            i for i, it in enumerate(self.items) if it.status == "posed" and it.pose is not None
        ]
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        names = unique_names([Path(self.items[i].image.replace("\\", "/")).stem for i in posed])
        written = []
        for i, name in zip(posed, names, strict=True):
            written.append(
                Path(
                    write_character_bvh(
                        out / f"{name}.bvh",
                        self.figure(i),
                        np.array(self.items[i].pose),
                        unit=unit,
                        rest=rest,
                        proportions=proportions,
                        placement=placement,
                    )
                )
            )
            if progress is not None:
                progress()
        return written

    def progress(self) -> dict[str, int]:
        """How many items have each status (every status present, zeros included)."""
        out = dict.fromkeys(STATUSES, 0)
        for it in self.items:
            out[it.status] += 1
        return out

    # --- validation -------------------------------------------------------------------
    def _checked_constraints(self, d: Any, where: str) -> dict:
        from core.solve.constraints import ConstraintSet

        try:
            return ConstraintSet.from_dict(d, self.character, where).to_dict()
        except ConstraintError as exc:
            raise SessionError(str(exc)) from None

    def _checked_pose(self, pose: Any, where: str) -> list[float] | None:
        if pose is None:
            return None
        n = self.character.n_pose
        if isinstance(pose, (str, bytes, Mapping)) or not hasattr(pose, "__len__"):
            raise SessionError(f"{where}: expected a list of {n} numbers or null")
        vals = list(pose)
        if len(vals) != n:
            raise SessionError(f"{where}: expected {n} numbers, got {len(vals)}")
        out = []
        for k, v in enumerate(vals):
            if isinstance(v, bool) or not isinstance(v, (int, float)) and not _is_np_number(v):
                raise SessionError(f"{where}[{k}]: expected a number, got {short(v)}")
            try:
                f = float(v)
            except OverflowError:
                f = math.inf
            if not math.isfinite(f):
                raise SessionError(f"{where}[{k}]: must be finite, got {short(v)}")
            if abs(f) > MAX_POSE_VALUE:
                raise SessionError(
                    f"{where}[{k}]: must be within +-{MAX_POSE_VALUE:g} (metres or radians), "
                    f"got {short(v)}"
                )
            out.append(f)
        return out

    # --- files ------------------------------------------------------------------------
    def to_dict(self, folder: Path | None = None) -> dict:
        """The JSON document; image paths relative to ``folder`` when inside it."""
        items = []
        for i, it in enumerate(self.items):
            d = it.to_dict()
            d["image"] = self._stored_image(i, folder) if folder is not None else it.image
            items.append(d)
        d = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "current": self.current,
            "items": items,
        }
        if self.proportions is not None:
            d["proportions"] = self.proportions.to_dict()
        return d

    def _stored_image(self, i: int, folder: Path) -> str:
        p = self.resolve_image(i)
        try:
            return p.relative_to(Path(os.path.abspath(folder))).as_posix()
        except ValueError:
            return str(p)

    def save(self, path: str | os.PathLike | None = None) -> Path:
        """Write the session atomically to ``path`` (default: where it was loaded or last
        saved); image paths are rewritten relative to the new folder. Removes the
        autosave this session wrote (it is now older than the file)."""
        if path is None and self.path is None:
            raise SessionError("the session has never been saved: give a file name")
        target = Path(os.path.abspath(path if path is not None else self.path))
        from core.util.fileio import atomic_write_text

        d = self.to_dict(target.parent)
        atomic_write_text(target, json.dumps(d, indent=1) + "\n")
        old_autosave = self.autosave_path(self.path) if self.path is not None else None
        for it, di in zip(self.items, d["items"], strict=True):
            it.image = di["image"]
        self.path = target
        self._saved_revision = self._revision
        if self._owns_autosave and old_autosave is not None:
            try:
                old_autosave.unlink()
            except OSError:
                pass
            self._owns_autosave = False
        self.changed.emit("saved", None)
        return target

    @staticmethod
    def autosave_path(path: str | os.PathLike) -> Path:
        """``s.json`` -> ``s.json.autosave`` (same folder: the rename stays atomic)."""
        p = Path(path)
        return p.with_name(p.name + AUTOSAVE_SUFFIX)

    def autosave(self) -> bool:
        """Write the sibling autosave file (atomic) if there are edits since the last save
        or autosave; returns whether it wrote. A session that was never saved has no
        file name to put an autosave beside: nothing is written (``False``)."""
        if self.path is None or not self.dirty or self._revision == self._autosaved_revision:
            return False
        from core.util.fileio import atomic_write_text

        d = self.to_dict(self.path.parent)
        atomic_write_text(self.autosave_path(self.path), json.dumps(d, indent=1) + "\n")
        self._autosaved_revision = self._revision
        self._owns_autosave = True
        return True

    def discard_autosave(self) -> bool:
        """The user discarded this session's unsaved work (Discard on closing it):
        remove the autosave this object wrote or recovered, so the next open does not
        offer work the user chose to drop; an autosave another process wrote is left
        alone. Returns whether a file was removed. If the session stays open after all
        (the next one failed to open), its next :meth:`autosave` writes it again."""
        if self.path is None or not self._owns_autosave:
            return False
        self._owns_autosave = False
        self._autosaved_revision = -1  # no revision is -1: the next autosave writes
        return _unlink(self.autosave_path(self.path))

    @classmethod
    def drop_recovery(cls, path: str | os.PathLike) -> bool:
        """The user declined to recover ``path``'s autosave ("No" to Recover): remove
        it, so it is not offered again; returns whether a file was removed."""
        return _unlink(cls.autosave_path(path))

    @classmethod
    def has_recovery(cls, path: str | os.PathLike) -> bool:
        """Whether an autosave newer than the session file exists (the application did
        not save before it stopped), so :meth:`recover` would return unsaved work."""
        a = cls.autosave_path(path)
        try:
            at = a.stat().st_mtime_ns
        except OSError:
            return False
        try:
            return at >= Path(path).stat().st_mtime_ns
        except OSError:
            return True  # the session file itself is gone: the autosave is all there is

    @classmethod
    def recover(cls, path: str | os.PathLike, ch=None) -> Session:
        """Load the autosave of ``path`` as the session ``path`` (dirty: saving writes
        ``path`` and removes the autosave). Errors name the autosave file."""
        a = cls.autosave_path(path)
        s = cls.load(a, ch)
        s.path = Path(os.path.abspath(path))
        s._revision = s._saved_revision + 1
        s._autosaved_revision = s._revision
        s._owns_autosave = True
        return s

    @classmethod
    def load(cls, path: str | os.PathLike, ch=None) -> Session:
        """Read and validate a session file. Errors (:class:`SessionError`) name the file
        and the field (``s.json: items[3].pose: ...``) or, for malformed JSON, the line.
        Missing images are not errors: see :meth:`missing_images`."""
        from core.util.fileio import read_json

        path = Path(path)
        d = read_json(path, SessionError, "a session")
        s = cls(ch)
        try:
            s._read(d)
        except SessionError as exc:
            raise SessionError(f"{path}: {exc}") from None
        s.path = Path(os.path.abspath(path))
        return s

    def _read(self, d: Any) -> None:
        check_format(d, SessionError, None, format=FORMAT, versions=READ_VERSIONS, kind="a session")
        unknown = set(d) - _TOP_FIELDS
        if unknown:
            raise SessionError(f"unknown field(s) {', '.join(sorted(unknown))}")
        raw = d.get("items", [])
        if not isinstance(raw, list):
            raise SessionError("field 'items': expected a list")
        if len(raw) > MAX_SESSION_ITEMS:
            raise SessionError(
                f"field 'items': {len(raw):,} photos, more than the {MAX_SESSION_ITEMS:,} "
                "a session holds (split it into several sessions)"
            )
        items = [self._read_item(r, f"items[{i}]") for i, r in enumerate(raw)]
        cur = d.get("current", 0)
        if isinstance(cur, bool) or not isinstance(cur, int):
            raise SessionError(f"field 'current': expected an integer, got {cur!r}")
        if items and not 0 <= cur < len(items) or not items and cur != 0:
            raise SessionError(f"field 'current': {cur} is not an item (0..{len(items) - 1})")
        prop = d.get("proportions")
        try:
            prop = None if prop is None else Proportions.from_dict(prop, "proportions")
        except ConstraintError as exc:
            raise SessionError(str(exc)) from None
        self.items, self.current, self.proportions = items, cur, prop

    def _read_item(self, r: Any, where: str) -> SessionItem:
        if not isinstance(r, Mapping):
            raise SessionError(f"{where}: expected an object, got {type(r).__name__}")
        unknown = set(r) - _ITEM_FIELDS
        if unknown:
            raise SessionError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
        image = checked_image_path(r.get("image"), f"{where}.image")
        if "constraints" not in r:
            raise SessionError(f"{where}.constraints: missing")
        item = SessionItem(
            image=image,
            constraints=self._checked_constraints(r["constraints"], f"{where}.constraints"),
            pose=self._checked_pose(r.get("pose"), f"{where}.pose"),
            status=_checked_status(r.get("status", "todo"), f"{where}.status"),
            note=_checked_note(r.get("note", ""), f"{where}.note"),
        )
        if item.status == "posed" and item.pose is None:
            raise SessionError(f"{where}.status: 'posed' needs a pose")
        return item


def _unlink(p: Path) -> bool:
    """Remove ``p``; whether it was there (a file already gone is not an error)."""
    try:
        p.unlink()
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise SessionError(f"{p}: not removed ({exc.strerror or exc})") from None
    return True


def _reason(exc: Exception, path: Path) -> str:
    """An error's message without the file name it starts with (listed beside it)."""
    msg = str(exc)
    for prefix in (f"{path}: ", f"{path.name}: "):
        if msg.startswith(prefix):
            return msg[len(prefix) :]
    return msg


def checked_image_path(image: Any, where: str) -> str:
    """An image path as a session stores it: a non-empty string without NUL bytes, at
    most :data:`~core.limits.MAX_PATH_CHARS` long, each part at most
    :data:`~core.limits.MAX_NAME_BYTES` bytes (what file systems take)."""
    if not isinstance(image, str) or not image:
        raise SessionError(f"{where}: expected a file path, got {short(image)}")
    if "\0" in image:
        raise SessionError(f"{where}: a file path cannot hold a NUL character")
    if len(image) > MAX_PATH_CHARS:
        raise SessionError(f"{where}: {len(image):,} characters, longer than any file path")
    for part in image.replace("\\", "/").split("/"):
        if len(part.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES:
            raise SessionError(
                f"{where}: file name {short(part, 40)} is longer than {MAX_NAME_BYTES} bytes"
            )
    return image


#: Longest stem of an exported file: room for "-NNNN" and ".bvh" within a file name.
_MAX_STEM_BYTES = MAX_NAME_BYTES - 16


def _fit_stem(stem: str) -> str:
    b = stem.encode("utf-8", "surrogateescape")
    if len(b) <= _MAX_STEM_BYTES:
        return stem
    return b[:_MAX_STEM_BYTES].decode("utf-8", "ignore")


def unique_names(stems: list[str]) -> list[str]:
    """``a, a, A`` -> ``a, a-2, A-3``: distinct also on case-insensitive file systems
    (stems cut to fit a file name with the suffix)."""
    used: set[str] = set()
    out = []
    for stem in map(_fit_stem, stems):
        name, k = stem, 1
        while name.lower() in used:
            k += 1
            name = f"{stem}-{k}"
        used.add(name.lower())
        out.append(name)
    return out


def _is_np_number(v: Any) -> bool:
    import numpy as np

    return isinstance(v, np.number) and not isinstance(v, np.complexfloating)


def _checked_status(v: Any, where: str) -> str:
    if not isinstance(v, str) or v not in STATUSES:
        raise SessionError(f"{where}: expected one of {', '.join(STATUSES)}, got {short(v)}")
    return str(v)


def _checked_note(v: Any, where: str) -> str:
    if not isinstance(v, str):
        raise SessionError(f"{where}: expected a string, got {short(v)}")
    return v
