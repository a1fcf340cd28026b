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
from pathlib import Path
from typing import Any

from core.annotate.items import ITEM_FIELDS, MemoryItems, SessionItem, StoreItems
from core.annotate.store import is_store, wants_store
from core.body.proportions import Proportions
from core.errors import ConstraintError, PosetraceError, SessionError
from core.limits import (
    MAX_NAME_BYTES,
    MAX_PATH_CHARS,
    MAX_POSE_VALUE,
    MAX_SESSION_ITEMS,
    MAX_STORE_ITEMS,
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
JOURNAL_FORMAT = "posetrace-session-journal"
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")

_ITEM_FIELDS = set(ITEM_FIELDS)
_TOP_FIELDS = {"format", "version", "current", "items", "proportions"}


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


def _is_file_str(p: str) -> bool:
    try:
        return os.path.isfile(p)
    except (OSError, ValueError):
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
        #: the photos: a list (a JSON session) or read lazily from the store
        self.items: MemoryItems | StoreItems = MemoryItems()
        self.store = None  # the open SessionStore of a store-backed session
        self.current = 0
        #: the figure new photos get (None: no proportions, the standard character)
        self.proportions: Proportions | None = None
        self.path: Path | None = None
        self.changed = Signal()
        self._revision = 0  # bumped on every edit
        self._saved_revision = 0
        self._autosaved_revision = 0
        self._owns_autosave = False  # the autosave file holds this object's work
        self._base_file: tuple[int, int] | None = None  # the JSON file read or written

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
        limit = self.max_items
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
            if len(self.items) + len(new) >= limit:
                raise SessionError(
                    f"{p}: the session would hold more than {limit:,} photos "
                    + (
                        "(a store holds at most that)"
                        if self.store is not None
                        else "(a JSON session holds at most that: save it as a store, a name "
                        "not ending in .json)"
                    )
                )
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
        return Path(self.image_path(i))

    def image_paths(self) -> list[str]:
        """Every item's :meth:`image_path`, in order (one pass: the window's list)."""
        base = str(self.path.parent) if self.path is not None else os.getcwd()
        isabs, join, norm = os.path.isabs, os.path.join, os.path.normpath
        out = []
        for i in range(len(self.items)):
            p = self.items.image(i)
            out.append(p if isabs(p) else norm(join(base, p)))
        return out

    def image_path(self, i: int) -> str:
        """:meth:`resolve_image` as a string (os.path: a 100,000-photo list is not
        100,000 ``Path`` objects)."""
        p = self.items.image(self._check_index(i))
        if os.path.isabs(p):
            return p
        base = str(self.path.parent) if self.path is not None else os.getcwd()
        return os.path.abspath(os.path.join(base, p))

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
        self.items.touch(i, {"image"})
        self._edit("updated", i)
        return self.items[i]

    def missing_images(self) -> list[int]:
        """Indices of the items whose image file does not exist (moved or deleted)."""
        return [i for i, p in enumerate(self.image_paths()) if not _is_file_str(p)]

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
        c = self.current
        self.items.move(i, j)
        if c == i:
            self.current = j
        elif i < c <= j:
            self.current = c - 1
        elif j <= c < i:
            self.current = c + 1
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
            if self.items.status(i) == "todo":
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
        old = item.to_dict()
        item.constraints, item.pose = new["constraints"], new["pose"]
        item.status, item.note = new["status"], new["note"]
        self.items.touch(i, {f for f in fields if new[f] != old[f]})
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
        out = []
        for i in range(len(self.items)):
            sm = self.items.summary(i)
            if sm.status == "skipped" or only_todo and sm.status == "posed":
                continue
            if sm.n_enabled or sm.n_sketches:
                out.append(i)
        return out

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
            i
            for i in range(len(self.items))
            if self.items.status(i) == "posed" and self.items.summary(i).has_pose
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
        for i in range(len(self.items)):
            out[self.items.status(i)] += 1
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

    def export_json(self, path: str | os.PathLike) -> Path:
        """Write the whole session as a JSON session file (atomic), the session staying
        where it is (``posetrace session export-json``)."""
        from core.util.fileio import atomic_write_text

        target = Path(os.path.abspath(path))
        if len(self.items) > MAX_SESSION_ITEMS:
            raise SessionError(
                f"{target}: {len(self.items):,} photos, more than the {MAX_SESSION_ITEMS:,} "
                "a JSON session holds"
            )
        atomic_write_text(target, json.dumps(self.to_dict(target.parent), indent=1) + "\n")
        return target

    def _stored_image(self, i: int, folder: Path) -> str:
        p = self.resolve_image(i)
        try:
            return p.relative_to(Path(os.path.abspath(folder))).as_posix()
        except ValueError:
            return str(p)

    def save(self, path: str | os.PathLike | None = None) -> Path:
        """Write the session to ``path`` (default: where it was loaded or last saved);
        image paths are rewritten relative to the new folder. Removes the autosave this
        session wrote (it is now older than the file).

        A store-backed session saved where it is writes only what changed since its last
        save, in one transaction. Another target is written whole and atomically: a
        store for a name not ending in ``.json`` (or an existing store), else JSON
        (:func:`core.annotate.store.wants_store`); the session then lives there."""
        if path is None and self.path is None:
            raise SessionError("the session has never been saved: give a file name")
        target = Path(os.path.abspath(path if path is not None else self.path))
        old_autosave = self.autosave_path(self.path) if self.path is not None else None
        if self.store is not None and target == self.store.path:
            self.items.flush(self._meta(), lambda i: self._stored_image(i, target.parent))
        elif wants_store(target):
            self._write_store(target)
        else:
            self._write_json(target)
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

    def _meta(self) -> dict:
        p = None if self.proportions is None else self.proportions.to_dict()
        return {"current": self.current, "proportions": p}

    def _write_json(self, target: Path) -> None:
        from core.util.fileio import atomic_write_text

        if len(self.items) > MAX_SESSION_ITEMS:
            raise SessionError(
                f"{target}: {len(self.items):,} photos, more than the {MAX_SESSION_ITEMS:,} a "
                "JSON session holds: save it as a store (a name not ending in .json)"
            )
        d = self.to_dict(target.parent)
        atomic_write_text(target, json.dumps(d, indent=1) + "\n")
        items = list(self.items)
        for it, di in zip(items, d["items"], strict=True):
            it.image = di["image"]
        self._close_store()
        self.items = MemoryItems(items)  # what the file holds now
        self._base_file = _file_stamp(target)

    def _write_store(self, target: Path) -> None:
        """The whole session as a new store at ``target`` (built beside it, then renamed
        over it: a failure leaves the old file)."""
        from core.annotate.store import SessionStore

        tmp = target.with_name(f"{target.name}.new-{os.getpid()}")
        for p in (tmp, Path(f"{tmp}-wal"), Path(f"{tmp}-shm")):
            p.unlink(missing_ok=True)
        folder = target.parent
        images = [self._stored_image(i, folder) for i in range(len(self.items))]
        try:
            with SessionStore.create(tmp, self._meta()) as st, st.transaction():
                st.insert(
                    (
                        self.items[i].to_dict() | {"image": images[i]}
                        for i in range(len(self.items))
                    ),
                    (float(i) for i in range(len(self.items))),
                )
            for p in (Path(f"{target}-wal"), Path(f"{target}-shm")):
                p.unlink(missing_ok=True)
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
        self._close_store()
        self.store = SessionStore.open(target)
        self.items = StoreItems(self.store, self._read_row)

    def _close_store(self) -> None:
        if self.store is not None:
            self.store.close()
            self.store = None

    def close(self) -> None:
        """Close the store file of a store-backed session (unsaved edits are dropped)."""
        self._close_store()

    @staticmethod
    def autosave_path(path: str | os.PathLike) -> Path:
        """``s.json`` -> ``s.json.autosave`` (same folder: the rename stays atomic)."""
        p = Path(path)
        return p.with_name(p.name + AUTOSAVE_SUFFIX)

    def autosave(self) -> bool:
        """Write the sibling autosave file (atomic) if there are edits since the last save
        or autosave; returns whether it wrote. A session that was never saved has no
        file name to put an autosave beside: nothing is written (``False``). It holds
        only what changed since the last save (:meth:`_journal`, for a JSON session
        :meth:`_json_journal`), so it costs the edits, not the session (a JSON session
        of 10,000 photos written whole: 14.0 s and 82.9 MB in the window, ``posetrace
        bench window-open``, docs/sessions.md); after a move of a JSON session's photos
        it is the whole session."""
        if self.path is None or not self.dirty or self._revision == self._autosaved_revision:
            return False
        from core.util.fileio import atomic_write_text

        d = self._journal() if self.store is not None else self._json_journal()
        if d is not None:
            text = json.dumps(d, separators=(",", ":")) + "\n"
        else:  # the whole session
            text = json.dumps(self.to_dict(self.path.parent), indent=1) + "\n"
        atomic_write_text(self.autosave_path(self.path), text)
        self._autosaved_revision = self._revision
        self._owns_autosave = True
        return True

    def _journal(self) -> dict:
        """A store-backed session's unsaved edits: changed fields of photos (by row
        id), new photos, removed ones, new positions, the current photo and figure."""
        it = self.items
        rows = []
        for key in sorted({*it.new, *it.dirty, *it.moved}):
            i = it.index_of(key)
            row = it.rows[i]
            entry: dict[str, Any] = {"key": key, "pos": row.pos}
            d = row.item.to_dict() if row.item is not None else {}
            if key in it.new:
                entry["item"] = d | {"image": str(self.resolve_image(i))}
            elif it.dirty.get(key):
                entry["fields"] = {f: d[f] for f in sorted(it.dirty[key])}
                if "image" in entry["fields"]:
                    entry["fields"]["image"] = str(self.resolve_image(i))
            rows.append(entry)
        return {"format": JOURNAL_FORMAT, "version": 1, "removed": sorted(it.removed),
                "rows": rows} | self._meta()  # fmt: skip

    def _json_journal(self) -> dict | None:
        """A JSON session's unsaved edits against its file, as :meth:`_journal` with
        each photo named by its place in the file (``key``) and the file's size and
        time (``base``: the edits are for that file only); None when they cannot be
        said so (photos moved, or the session not read from or written to its file)."""
        it = self.items
        if it.moved or self._base_file is None:
            return None
        key_of = {id(x): k for k, x in enumerate(it.base)}
        rows: list[dict] = []
        kept: set[int] = set()
        last, added = -1, False
        for i, x in enumerate(it):
            k = key_of.get(id(x))
            if k is None:  # added since: appended when recovered
                added = True
                rows.append({"item": x.to_dict() | {"image": str(self.resolve_image(i))}})
                continue
            if added or k < last:
                return None  # another order than the file's: not said by keys
            last = k
            kept.add(k)
            fields = it.dirty.get(id(x))
            if fields:
                d = x.to_dict()
                entry = {f: d[f] for f in sorted(fields)}
                if "image" in entry:
                    entry["image"] = str(self.resolve_image(i))
                rows.append({"key": k, "fields": entry})
        size, mtime = self._base_file
        return {
            "format": JOURNAL_FORMAT,
            "version": 1,
            # (a string: JSON numbers read here stay within 1e15, nanoseconds do not)
            "base": {"size": size, "mtime_ns": str(mtime), "items": len(it.base)},
            "removed": [k for k in range(len(it.base)) if k not in kept],
            "rows": rows,
        } | self._meta()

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
        not save before it stopped), so :meth:`recover` would return unsaved work. A
        store's autosave holds only unsaved edits (other processes write the store
        itself): it counts while it exists."""
        a = cls.autosave_path(path)
        try:
            at = a.stat().st_mtime_ns
        except OSError:
            return False
        if is_store(path):
            return True
        try:
            return at >= Path(path).stat().st_mtime_ns
        except OSError:
            return True  # the session file itself is gone: the autosave is all there is

    @classmethod
    def recover(cls, path: str | os.PathLike, ch=None) -> Session:
        """Load the autosave of ``path`` as the session ``path`` (dirty: saving writes
        ``path`` and removes the autosave). Errors name the autosave file."""
        from core.util.fileio import read_json

        a = cls.autosave_path(path)
        if is_store(path):
            s = cls.load(path, ch)
            try:
                s._apply_journal(read_json(a, SessionError, "a session autosave"))
            except SessionError as exc:
                s.close()
                raise SessionError(f"{a}: {exc}") from None
        else:
            j = read_json(a, SessionError, "a session autosave")
            if isinstance(j, Mapping) and j.get("format") == JOURNAL_FORMAT:
                s = cls._recover_json(Path(path), a, j, ch)
            else:  # the whole session (photos were moved, or an older posetrace's)
                s = cls.load(a, ch)
                s._base_file = None  # not the file at path: the next autosave is whole
        s.path = Path(os.path.abspath(path))
        s._revision = s._saved_revision + 1
        s._autosaved_revision = s._revision
        s._owns_autosave = True
        return s

    @classmethod
    def _recover_json(cls, path: Path, a: Path, j: Mapping, ch=None) -> Session:
        """The JSON session ``path`` with the edits of its autosave ``a`` (journal
        ``j``), which must be for the file as it is (else :class:`SessionError`: the
        file was written since, and the autosave is left alone)."""
        base = j.get("base")
        stamp = _file_stamp(path)
        if stamp is None:
            raise SessionError(
                f"{a}: holds the unsaved edits of {path.name}, which is gone: put the "
                "session file back to recover them"
            )
        if not isinstance(base, Mapping) or (base.get("size"), base.get("mtime_ns")) != (
            stamp[0],
            str(stamp[1]),
        ):
            raise SessionError(
                f"{a}: its edits are for {path.name} as it was when they were made, and the "
                "file was written since: open the session without recovering them"
            )
        s = cls.load(path, ch)
        try:
            if base.get("items") != len(s.items):
                raise SessionError(
                    f"base.items: {base.get('items')!r}, the file has {len(s.items)}"
                )
            s._apply_journal(j)
        except SessionError as exc:
            raise SessionError(f"{a}: {exc}") from None
        return s

    def _apply_journal(self, j: Any) -> None:
        if not isinstance(j, Mapping) or j.get("format") != JOURNAL_FORMAT:
            raise SessionError(f"field 'format': expected {JOURNAL_FORMAT!r}")
        it = self.items
        for key in j.get("removed", []):
            i = it.index_of(key)
            if i is not None:
                it.pop(i)
        for k, e in enumerate(j.get("rows", [])):
            where = f"rows[{k}]"
            if not isinstance(e, Mapping):
                raise SessionError(f"{where}: expected an object")
            if "item" in e:
                it.append(self._read_item(e["item"], f"{where}.item"))
                i = len(it) - 1
            else:
                i = it.index_of(e.get("key"))
                if i is None:
                    continue  # removed from the store since: nothing to apply it to
                f = dict(e.get("fields", {}))
                image = f.pop("image", None)
                if image is not None:
                    it[i].image = checked_image_path(image, f"{where}.fields.image")
                    it.touch(i, {"image"})
                if f:
                    self.update_item(i, **f)
            pos = e.get("pos")
            if isinstance(pos, (int, float)) and not isinstance(pos, bool) and math.isfinite(pos):
                it.set_position(i, float(pos))
        it.sort_by_position()
        cur = j.get("current", 0)
        if isinstance(cur, int) and not isinstance(cur, bool) and 0 <= cur < max(1, len(it)):
            self.current = cur
        self.proportions = _checked_proportions(j.get("proportions"))

    @classmethod
    def load(cls, path: str | os.PathLike, ch=None) -> Session:
        """Read and validate a session file: JSON (validated whole) or a store (each
        photo validated when it is first read). Errors (:class:`SessionError`) name the
        file and the field (``s.json: items[3].pose: ...``, ``s.ptsession: photo 17
        (items[16]).pose: ...``) or, for malformed JSON, the line. Missing images are
        not errors: see :meth:`missing_images`."""
        from core.util.fileio import read_json

        path = Path(path)
        if is_store(path):
            return cls._open_store(path, ch)
        stamp = _file_stamp(path)
        d = read_json(path, SessionError, "a session")
        s = cls(ch)
        try:
            s._read(d)
        except SessionError as exc:
            raise SessionError(f"{path}: {exc}") from None
        s.path = Path(os.path.abspath(path))
        s._base_file = stamp
        return s

    @classmethod
    def _open_store(cls, path: Path, ch=None) -> Session:
        from core.annotate.store import SessionStore

        st = SessionStore.open(path)
        s = cls(ch)
        try:
            s.store = st
            s.items = StoreItems(st, s._read_row)
            n = len(s.items)
            if n > MAX_STORE_ITEMS:
                raise SessionError(f"{n:,} photos, more than the {MAX_STORE_ITEMS:,} a store holds")
            statuses = set(STATUSES)
            for i, row in enumerate(s.items.rows):
                sm = row.s
                if (
                    _short_plain_path(sm.image)
                    and sm.status in statuses
                    and isinstance(sm.note, str)
                    and (sm.has_pose or sm.status != "posed")
                ):
                    continue  # the common case, checked without naming the photo
                where = f"photo {row.key} (items[{i}])"
                checked_image_path(sm.image, f"{where}.image")
                _checked_status(sm.status, f"{where}.status")
                _checked_note(sm.note, f"{where}.note")
                if sm.status == "posed" and not sm.has_pose:
                    raise SessionError(f"{where}.status: 'posed' needs a pose")
            meta = st.meta()
            cur = meta.get("current", 0)
            if isinstance(cur, bool) or not isinstance(cur, int) or not 0 <= cur < max(1, n):
                raise SessionError(f"meta 'current': {cur!r} is not a photo (0..{n - 1})")
            s.current = cur
            s.proportions = _checked_proportions(meta.get("proportions"))
        except SessionError as exc:
            st.close()
            raise SessionError(f"{st.path}: {exc}") from None
        s.path = st.path
        return s

    def _read_row(self, row, i: int) -> SessionItem:
        """Photo ``i`` of the store, validated (errors name the file, photo and field)."""
        where = f"photo {row.key} (items[{i}])"
        try:
            cons, pose = self.store.data(row.key)
            if not isinstance(cons, Mapping):
                raise SessionError(f"{where}.constraints: expected an object")
            item = SessionItem(
                image=row.s.image,
                constraints=self._checked_constraints(cons, f"{where}.constraints"),
                pose=self._checked_pose(pose, f"{where}.pose"),
                status=row.s.status,
                note=row.s.note,
            )
        except SessionError as exc:
            msg = str(exc)
            if msg.startswith(f"photo {row.key}."):
                msg = where + msg[len(f"photo {row.key}") :]
            raise SessionError(f"{self.store.path}: {msg}") from None
        if item.status == "posed" and item.pose is None:
            raise SessionError(f"{self.store.path}: {where}.status: 'posed' needs a pose")
        return item

    # --- batch results ----------------------------------------------------------------
    @property
    def max_items(self) -> int:
        """Most photos this session holds (a store: :data:`~core.limits.MAX_STORE_ITEMS`;
        JSON: :data:`~core.limits.MAX_SESSION_ITEMS`)."""
        return MAX_STORE_ITEMS if self.store is not None else MAX_SESSION_ITEMS

    def item_key(self, i: int) -> int:
        """A name of item ``i`` that stays while others are added or removed (a store's
        row id; a JSON session's index: its commands hold the file alone)."""
        return self.items.key(self._check_index(i))

    def item_revision(self, i: int) -> int:
        """How many times item ``i``'s row was written (a store; 0 for JSON)."""
        return self.items.revision(self._check_index(i))

    def index_of_key(self, key: int) -> int | None:
        if self.store is None:
            return key if 0 <= key < len(self.items) else None
        return self.items.index_of(key)

    def store_result(
        self,
        i: int,
        rev: int,
        pose: Any = None,
        status: str | None = None,
        proportions: Any = None,
        constraints: dict | None = None,
    ) -> bool:
        """Store a batch job's result on item ``i`` durably (a store: one transaction,
        now; JSON: the file saved) and return True, or False (nothing written) when the
        store's row was changed by someone else since revision ``rev``, the revision the
        job was made from: its result is for constraints the photo no longer has. A
        solve gives ``pose``, ``status`` and its figure's ``proportions`` (a dict), a
        detection the new ``constraints``. Validated first, as :meth:`update_item`."""
        i = self._check_index(i)
        where = f"items[{i}]"
        fields: dict[str, Any] = {}
        if constraints is not None:
            fields["constraints"] = self._checked_constraints(constraints, f"{where}.constraints")
        if pose is not None:
            fields["pose"] = self._checked_pose(pose, f"{where}.pose")
            mine = self.item_proportions(i)
            if proportions is not None and mine is not None:
                p = Proportions.from_dict(proportions, f"{where}.proportions").with_fit(mine.fit)
                fields["constraints"] = dict(self.items[i].constraints) | {
                    "proportions": p.to_dict()
                }
        if status is not None:
            fields["status"] = _checked_status(status, f"{where}.status")
            if status == "posed" and "pose" not in fields and self.items[i].pose is None:
                raise SessionError(f"{where}.status: 'posed' needs a pose")
        if self.store is None:
            self.update_item(i, **fields)
            self.save()
            return True
        if not self.items.store_result(i, fields, rev):
            self.items.reread(i)
            return False
        self.changed.emit("updated", i)
        return True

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
        prop = _checked_proportions(d.get("proportions"))
        self.items, self.current, self.proportions = MemoryItems(items), cur, prop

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


def _checked_proportions(prop: Any) -> Proportions | None:
    try:
        return None if prop is None else Proportions.from_dict(prop, "proportions")
    except ConstraintError as exc:
        raise SessionError(str(exc)) from None


def _file_stamp(path: str | os.PathLike) -> tuple[int, int] | None:
    """A file's size and modification time (what tells the file has been written)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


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


def _short_plain_path(image: Any) -> bool:
    """A path :func:`checked_image_path` accepts, told quickly: no longer than one file
    name may be (so no part is longer either), no NUL (opening a 100,000-photo store
    checks every photo's)."""
    return (
        type(image) is str
        and 0 < len(image) <= MAX_NAME_BYTES
        and "\0" not in image
        and len(image.encode("utf-8", "surrogateescape")) <= MAX_NAME_BYTES
    )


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
