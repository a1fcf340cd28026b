"""A session's photos as a sequence: all in memory (a JSON session) or read lazily from
its store (:mod:`core.annotate.store`), with the same interface.

:class:`MemoryItems` is a list of :class:`SessionItem`. :class:`StoreItems` holds one
small :class:`Row` per photo (what a list of photos shows: image, status, counts) and
reads a photo's constraint set and pose only when the photo itself is asked for
(``items[i]``), keeping at most :data:`CACHE_ITEMS` unchanged photos read. It remembers
which fields of which photos changed, which photos were added, removed or moved, so a
save writes only those (:meth:`StoreItems.flush`), in one transaction.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from core.annotate.store import SessionStore, Summary, derived

#: Unchanged photos kept read (constraint sets parsed) by a lazily read session.
CACHE_ITEMS = 2048
ITEM_FIELDS = ("image", "constraints", "pose", "status", "note")


@dataclass
class SessionItem:
    """One photo of a session (see :mod:`core.annotate.session` for each field)."""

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


@dataclass
class ItemSummary:
    """What a list of photos shows of one photo, without its constraint set."""

    image: str
    status: str
    note: str
    has_pose: bool
    n_constraints: int
    n_enabled: int
    n_keypoints: int
    n_sketches: int


def summary_of(it: SessionItem) -> ItemSummary:
    return ItemSummary(it.image, it.status, it.note, it.pose is not None, **derived(it.constraints))


class MemoryItems(list):
    """A JSON session's photos: a plain list, with the accessors :class:`StoreItems` has.

    It remembers the photos the file holds (:attr:`base`, in the file's order: a photo's
    *key* is its place there) and which fields of which photos changed since the file
    was read or written, so an autosave can write only those
    (:meth:`core.annotate.session.Session.autosave`)."""

    def __init__(self, items: Any = ()) -> None:
        super().__init__(items)
        self._pos: dict[int, int] | None = None
        self.mark_clean()

    def mark_clean(self) -> None:
        """The photos as the file now holds them (just read or written)."""
        #: the file's photos, in its order (held, so their ids stay theirs)
        self.base: list[SessionItem] = list(self)
        #: id(item) -> fields changed since
        self.dirty: dict[int, set[str]] = {}
        #: whether a photo was moved since (then an autosave is the whole session)
        self.moved = False

    def index_of(self, key: int) -> int | None:
        """The index now of the photo ``key``-th in the file (None: removed since)."""
        if isinstance(key, bool) or not isinstance(key, int) or not 0 <= key < len(self.base):
            return None
        if self._pos is None:
            self._pos = {id(x): i for i, x in enumerate(self)}
        return self._pos.get(id(self.base[key]))

    def append(self, item: SessionItem) -> None:
        self._pos = None
        super().append(item)

    def pop(self, i: int = -1) -> SessionItem:
        self._pos = None
        return super().pop(i)

    def insert(self, i: int, item: SessionItem) -> None:
        self._pos = None
        super().insert(i, item)

    def status(self, i: int) -> str:
        return self[i].status

    def image(self, i: int) -> str:
        return self[i].image

    def summary(self, i: int) -> ItemSummary:
        return summary_of(self[i])

    def key(self, i: int) -> int:
        return i

    def revision(self, i: int) -> int:
        return 0

    def touch(self, i: int, fields: set[str]) -> None:
        """Item ``i`` (changed in place) has new ``fields``."""
        if fields:
            self.dirty.setdefault(id(self[i]), set()).update(fields)

    def move(self, i: int, j: int) -> None:
        self.insert(j, self.pop(i))
        self.moved = True

    def sort_by_position(self) -> None:
        """(A JSON session's photos keep their order: nothing to sort.)"""

    @property
    def changed_rows(self) -> int:
        return 0


class Row:
    """A photo of a store: its summary, and its item once read."""

    __slots__ = ("key", "pos", "s", "rev", "item")

    def __init__(self, key: int, pos: float, s: ItemSummary, rev: int, item=None) -> None:
        self.key, self.pos, self.s, self.rev, self.item = key, pos, s, rev, item


def _row(sm: Summary) -> Row:
    s = ItemSummary(
        sm.image, sm.status, sm.note, bool(sm.has_pose), sm.n_constraints, sm.n_enabled,
        sm.n_keypoints, sm.n_sketches,
    )  # fmt: skip
    return Row(sm.id, sm.pos, s, sm.rev)


class StoreItems:
    """A store's photos, read lazily (see the module doc). ``read(row, index)`` makes a
    row's validated :class:`SessionItem` from the store (the session's reader)."""

    def __init__(self, store: SessionStore, read: Callable[[Row, int], SessionItem]) -> None:
        self.store = store
        self._read = read
        self.rows: list[Row] = [
            Row(r[0], r[1], ItemSummary(r[2], r[3], r[4], bool(r[5]), *r[6:10]), r[10])
            for r in store.summary_rows()
        ]
        self._cached: OrderedDict[int, Row] = OrderedDict()  # clean rows read, oldest first
        self.dirty: dict[int, set[str]] = {}  # key -> fields changed
        self.new: set[int] = set()  # keys (negative) of rows not in the store yet
        self.removed: set[int] = set()
        self.moved: set[int] = set()
        self._next_temp = -1
        self._index: dict[int, int] | None = None

    # --- the sequence -----------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self.rows)))]
        return self.item_of(self.rows[i], i)

    def __iter__(self) -> Iterator[SessionItem]:
        for i in range(len(self.rows)):
            yield self[i]

    def item_of(self, row: Row, i: int) -> SessionItem:
        if row.item is None:
            row.item = self._read(row, i % len(self.rows))
            if row.key not in self.dirty and row.key not in self.new:
                self._cached[row.key] = row
                while len(self._cached) > CACHE_ITEMS:
                    _, old = self._cached.popitem(last=False)
                    old.item = None
        elif row.key in self._cached:
            self._cached.move_to_end(row.key)
        return row.item

    def status(self, i: int) -> str:
        return self.rows[i].s.status

    def image(self, i: int) -> str:
        return self.rows[i].s.image

    def summary(self, i: int) -> ItemSummary:
        return self.rows[i].s

    def key(self, i: int) -> int:
        return self.rows[i].key

    def revision(self, i: int) -> int:
        return self.rows[i].rev

    def index_of(self, key: int) -> int | None:
        if self._index is None:
            self._index = {r.key: i for i, r in enumerate(self.rows)}
        return self._index.get(key)

    # --- edits ------------------------------------------------------------------------
    def touch(self, i: int, fields: set[str]) -> None:
        """Item ``i`` (read, then changed in place) has new ``fields``."""
        row = self.rows[i]
        row.s = summary_of(row.item)
        self._cached.pop(row.key, None)  # pinned until saved
        if row.key not in self.new:
            self.dirty.setdefault(row.key, set()).update(fields)

    def append(self, item: SessionItem) -> None:
        pos = self.rows[-1].pos + 1.0 if self.rows else 0.0
        self.rows.append(Row(self._temp_key(), pos, summary_of(item), 0, item))
        self.new.add(self.rows[-1].key)
        self._index = None

    def _temp_key(self) -> int:
        self._next_temp -= 1
        return self._next_temp

    def pop(self, i: int) -> SessionItem:
        item = self[i]
        row = self.rows.pop(i)
        self._cached.pop(row.key, None)
        if row.key in self.new:
            self.new.discard(row.key)
        else:
            self.removed.add(row.key)
            self.dirty.pop(row.key, None)
            self.moved.discard(row.key)
        self._index = None
        return item

    def move(self, i: int, j: int) -> None:
        row = self.rows.pop(i)
        self.rows.insert(j, row)
        lo = self.rows[j - 1].pos if j > 0 else None
        hi = self.rows[j + 1].pos if j + 1 < len(self.rows) else None
        if lo is None and hi is None:
            row.pos = 0.0
        elif lo is None:
            row.pos = hi - 1.0
        elif hi is None:
            row.pos = lo + 1.0
        else:
            row.pos = 0.5 * (lo + hi)
            if not lo < row.pos < hi:  # no room left between them: renumber all
                for k, r in enumerate(self.rows):
                    r.pos = float(k)
                    self.moved.add(r.key)
        self.moved.add(row.key)
        self._index = None

    @property
    def changed_rows(self) -> int:
        return len(self.dirty) + len(self.new) + len(self.removed) + len(self.moved)

    # --- writing ----------------------------------------------------------------------
    def flush(self, meta: dict[str, Any], stored_image: Callable[[int], str]) -> int:
        """Write what changed since the last flush, in one transaction; how many rows.
        ``stored_image(i)`` is item ``i``'s image as the file stores it."""
        n = 0
        changed = sorted({self.index_of(k) for k in (*self.new, *self.dirty, *self.moved)} - {None})
        with self.store.transaction():
            self.store.delete(self.removed)
            n += len(self.removed)
            for i in changed:
                row = self.rows[i]
                if row.key in self.new:
                    row.item.image = stored_image(i)
                    row.s.image = row.item.image
                    (key,) = self.store.insert([row.item.to_dict()], [row.pos])
                    self._index.pop(row.key, None)
                    self._index[key] = i
                    row.key, row.rev = key, 0
                    self._cached[key] = row
                    n += 1
                    continue
                fields = self.dirty.get(row.key) or set()
                if "image" in fields:
                    row.item.image = stored_image(i)
                    row.s.image = row.item.image
                d = {}
                if fields:
                    d = {f: v for f, v in row.item.to_dict().items() if f in fields}
                if row.key in self.moved:
                    d["pos"] = row.pos
                rev = self.store.update(row.key, d)
                if rev is not None:
                    row.rev = rev
                if row.item is not None:
                    self._cached[row.key] = row
                n += 1
            self.store.set_meta(**meta)
        self.new.clear()
        self.removed.clear()
        self.moved.clear()
        self.dirty.clear()
        return n

    def store_result(self, i: int, fields: dict[str, Any], expect_rev: int) -> bool:
        """Write a batch result for item ``i`` now, in its own transaction, unless the
        row changed in the store since revision ``expect_rev``; whether it was stored."""
        row = self.rows[i]
        with self.store.transaction():
            rev = self.store.update(row.key, fields, expect_rev=expect_rev)
        if rev is None:
            return False
        row.rev = rev
        item = row.item
        if item is not None:
            for f, v in fields.items():
                setattr(item, f, v)
        s = row.s
        if "status" in fields:
            s.status = fields["status"]
        if "pose" in fields:
            s.has_pose = fields["pose"] is not None
        if "constraints" in fields:
            for k, v in derived(fields["constraints"]).items():
                setattr(s, k, v)
        return True

    def reread(self, i: int) -> None:
        """Forget item ``i`` as read (its row changed in the store): read it again."""
        row = self.rows[i]
        sm = self.store.summary(row.key)
        if sm is None:
            return
        new = _row(sm)
        row.s, row.rev, row.item = new.s, new.rev, None
        self._cached.pop(row.key, None)

    def set_position(self, i: int, pos: float) -> None:
        """Give row ``i`` position ``pos`` (a recovered move; :meth:`sort_by_position`)."""
        row = self.rows[i]
        if row.pos != pos:
            row.pos = pos
            if row.key not in self.new:
                self.moved.add(row.key)

    def sort_by_position(self) -> None:
        self.rows.sort(key=lambda r: r.pos)
        self._index = None
