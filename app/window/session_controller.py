"""The window's session commands: photos and sessions opened, saved, autosaved and
recovered; the photo list; a photo opened, located, skipped, removed; Solve all; the
exports.

The rules are the models': :class:`core.annotate.session.Session` (files, autosave,
recovery) and :class:`core.annotate.workspace.Workspace` (the open photo, each photo's
Posing, when the open photo's work is copied into the session). This module asks what
to open or where to write (through :mod:`app.window.dialogs`), says what happened in
the status bar, and keeps the photo list, the window's title and the open photo's image
in step. The window builds the widgets and the menus and wires them here; the
background searches are :mod:`app.window.search_scheduler`'s, their answers come back
to :meth:`SessionController.search_answered` and :meth:`SessionController.batch_answered`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QMenu

from app.window import dialogs, settings
from app.window.dialogs import IMAGE_FILTER, JSON_FILTER, SESSION_FILTER
from app.window.photo_view import TOOL_HINTS, read_photo
from app.window.search_scheduler import SearchScheduler, plan_batch
from core.annotate.posing import SearchRequest
from core.annotate.session import Session
from core.annotate.workspace import Workspace
from core.errors import PosetraceError

#: Edits reach the session (the title's *, the autosave) this long after the last one:
#: a drag's or a run of key presses' poses are copied once, when the user rests, not
#: at each move (the copy rebuilds the photo list).
STORE_DELAY_MS = 400
#: The autosave's period: an unsaved session loses at most this much work in a crash
#: (only a session saved once has a file to autosave beside).
AUTOSAVE_MS = 20_000
#: what an export's placement means, in the status bar's words
PLACEMENT_WORDS = {
    "floor": "standing on the floor over the origin",
    "camera": "in the photo camera's place",
}


class SessionController:
    """The session commands of ``window`` (an ``app.window.main_window.MainWindow``:
    its status bar, photo list, photo and 3D views) on ``workspace``; searches asked
    through ``searches``."""

    def __init__(self, window: Any, workspace: Workspace, searches: SearchScheduler) -> None:
        self.window = window
        self.workspace = workspace
        self.searches = searches
        searches.on_edit = self.search_answered
        searches.on_batch = self.batch_answered
        #: edit searches answered (a test waits for the first)
        self.searches_done = 0
        self.store_timer = QTimer(window)
        self.store_timer.setSingleShot(True)
        self.store_timer.setInterval(STORE_DELAY_MS)
        self.store_timer.timeout.connect(self.store_current)
        self.autosave_timer = QTimer(window)
        self.autosave_timer.timeout.connect(self.autosave)

    @property
    def session(self) -> Session:
        return self.workspace.session

    def say(self, text: str, msecs: int = 8000) -> None:
        self.window.say(text, msecs)

    def _refused(self, exc: BaseException, title: str) -> None:
        """A file the user chose could not be read or written: said in the status bar
        and in a message (their work is unchanged)."""
        self.window.show_error(exc)
        dialogs.warning(self.window, title, str(exc))

    # ------------------------------------------------------------------ photos
    def open_photos(self, paths: list[str] | None = None) -> list[int]:
        """Add photos to the session (File > Open photos asks for them): the readable
        ones are opened, the others listed with the reason (one message)."""
        if paths is None:
            paths = dialogs.open_files(self.window, "Open photos", IMAGE_FILTER)
            if not paths:
                return []
        return self.add_photos(paths)

    def open_folder(self) -> list[int]:
        folder = dialogs.open_folder(self.window, "Open every photo of a folder")
        if not folder:
            return []
        return self.add_photos([folder])

    def open_sample(self) -> None:
        """The shipped sample photo (a mannequin in a held-out pose): try the tools."""
        from core.resources import resource_path

        self.add_photos([str(resource_path("photos/mannequin_kick.jpg"))])

    def add_photos(self, paths: list[str]) -> list[int]:
        skipped: list[tuple[Path, str]] = []
        idx = self.session.add_images(paths, skipped=skipped)
        self.refresh_photos()
        if idx:
            self.select_photo(idx[0])
        parts = [f"opened {len(idx)} photo(s)"]
        if not idx and not skipped:
            parts = ["nothing new: those photos are already in the session (or no images there)"]
        if skipped:
            lines = "\n".join(f"{p.name}: {why}" for p, why in skipped)
            parts.append(
                f"skipped {len(skipped)} unreadable: "
                + "; ".join(f"{p.name} ({why})" for p, why in skipped[:3])
                + ("…" if len(skipped) > 3 else "")
            )
            dialogs.warning(
                self.window,
                "Some photos were not opened",
                f"Opened {len(idx)} photo(s). Skipped {len(skipped)} that cannot be read:\n"
                + lines,
            )
        self.say("; ".join(parts), 15_000)
        return idx

    def select_photo(self, i: int) -> None:
        """Open photo ``i`` (the open one's work copied into the session first)."""
        ws, w = self.workspace, self.window
        if ws.index == i:
            return
        self.store_current()
        try:
            ws.open(i)
        except PosetraceError as exc:
            w.show_error(exc)
            return
        w.show_posing()
        self.show_image()
        w.view3d.frame(fit=True)
        if not ws.posing.hypotheses:  # e.g. solved in a batch: its alternatives, for Tab
            self.searches.start(adopt=False)
        w.photo_list.set_current(i)
        self.refresh_title()

    def show_image(self) -> None:
        """The open photo's image under the overlay (a blank canvas when it is missing:
        the pose and clicks are kept and File > Locate photo… finds it)."""
        path = self.session.resolve_image(self.workspace.index)
        img, problem = read_photo(path)  # as every reader decodes it (EXIF orientation too)
        if img is None:
            what = "missing" if not _exists(path) else f"unreadable ({problem or 'damaged'})"
            self.say(
                f"{path}: image {what}; the pose and clicks are kept (File > Locate photo… "
                "points the session at its new place)",
                20_000,
            )
        else:
            self.say(TOOL_HINTS[self.window.photo.tool], 0)
        self.window.photo.set_photo(img)

    def show_blank(self) -> None:
        """No photo open: a blank canvas with the standing figure."""
        self.workspace.blank()
        self.window.show_posing()
        self.window.photo.set_photo(None)
        self.window.view3d.frame(fit=True)

    def photo_row_changed(self, row: int) -> None:
        """The photo list's selection moved (a click, the arrow keys)."""
        if 0 <= row < len(self.session.items):
            self.select_photo(row)

    def step_photo(self, step: int) -> None:
        n = len(self.session.items)
        if not n:
            self.say("no photos yet: File > Open photos… (Ctrl+O)")
            return
        index = self.workspace.index
        i = 0 if index is None else (index + step) % n
        if i == index:
            self.say("this is the session's only photo")
            return
        self.select_photo(i)
        self.say(f"photo {i + 1} of {n}: {Path(self.session.items[i].image).name}")

    def next_todo(self) -> None:
        if not self.session.items:
            self.say("no photos yet: File > Open photos… (Ctrl+O)")
            return
        self.store_current()
        i = self.session.next_todo(self.workspace.index)
        if i is None or i == self.workspace.index:
            self.say(f"no other photo to pose ({self.session.progress()})")
            return
        self.select_photo(i)
        self.say(f"next photo to pose: {Path(self.session.items[i].image).name}")

    def need_photo(self) -> int:
        """The open photo's index; a refusal saying what to do when none is open."""
        if self.workspace.index is None:
            raise PosetraceError("no photo open: File > Open photos… (Ctrl+O) first")
        return self.workspace.index

    def toggle_skip(self) -> None:
        i = self.need_photo()
        self.store_current()
        status = self.workspace.toggle_skip()
        self.refresh_photos()
        self.refresh_title()
        self.say(f"{Path(self.session.items[i].image).name}: {status}")

    def remove_photo(self) -> None:
        i = self.need_photo()
        name = Path(self.session.items[i].image).name
        ans = dialogs.question(
            self.window,
            "Remove photo",
            f"Remove {name} from the session? Its clicks and pose are lost "
            "(the image file stays where it is).",
            ("yes", "cancel"),
            "cancel",
        )
        if ans != "yes":
            self.say(f"{name} kept")
            return
        self.workspace.remove(i)
        self.searches.new_generation()  # Solve-all answers name photos by their index
        self.refresh_photos()
        if self.session.items:
            self.select_photo(min(i, len(self.session.items) - 1))
        else:
            self.show_blank()
        self.refresh_title()
        self.say(f"removed {name} from the session")

    def locate_photo(self) -> None:
        """The open photo's file moved: point the session at its new place (the
        clicks and pose stay; the new file must have the same size)."""
        i = self.need_photo()
        old = self.session.resolve_image(i)
        path = dialogs.open_file(
            self.window,
            f"Locate {old.name}",
            IMAGE_FILTER,
            str(old.parent if old.parent.is_dir() else ""),
        )
        if not path:
            return
        self.session.relocate(i, path)
        self.show_image()
        self.refresh_photos()
        self.refresh_title()
        self.say(f"{old.name} is now {path}")

    def forget_posing(self, i: int) -> None:
        """Photo ``i``'s constraints changed in the session (a detection, an import):
        its Posing is rebuilt from there the next time it is opened."""
        self.workspace.forget(i)

    # ------------------------------------------------------------------ the open photo's work
    def store_soon(self) -> None:
        """An edit: copied into the session after :data:`STORE_DELAY_MS` of rest."""
        self.store_timer.start()

    def store_current(self) -> None:
        """Copy the open photo's constraints and pose into the session (when they
        changed since the last copy: browsing is not an edit)."""
        try:
            if not self.workspace.store_current():
                return
        except PosetraceError as exc:
            self.window.show_error(exc)
        self.refresh_photos()
        self.refresh_title()

    def refresh_photos(self) -> None:
        """The session's photos in the Photos list (:mod:`app.window.photo_list`)."""
        self.window.photo_list.refresh(self.session, self.workspace.index)

    def photos_menu(self, pos) -> None:
        """Right-click in the photo list: the photo under the mouse is opened first."""
        photos = self.window.photo_list
        row = photos.row_at(pos)
        if row is None:
            return
        self.select_photo(row)
        menu = QMenu(self.window)
        menu.setTitle(photos.text(row))
        for k in ("locate", "skip", "remove_photo"):
            menu.addAction(self.window.actions[k])
        dialogs.popup_menu(menu, photos.view.viewport().mapToGlobal(pos))

    def photos_checked(self, missing: int, n: int) -> None:
        """The Photos list's background check of the session's files is done (opening
        a session checks none: a 100,000-photo store opens without 100,000 stats)."""
        if missing:
            self.say(
                f"{missing:,} of {n:,} photo(s) missing: marked in the Photos list "
                "(File > Locate photo… points the session at a photo's new place)",
                15_000,
            )

    def refresh_title(self) -> None:
        s = self.session
        name = s.path.name if s.path else "unsaved session"
        dirty = " *" if s.dirty else ""
        self.window.setWindowTitle(f"posetrace – {name}{dirty}")

    # ------------------------------------------------------------------ sessions
    def save_session(self, ask: bool = False) -> bool:
        """Save (``ask``, or never saved: Save as, asking where); whether saved."""
        self.store_current()
        path = self.session.path
        if ask or path is None:
            fn = dialogs.save_file(self.window, "Save session", "session.json", SESSION_FILTER)
            if not fn:
                return False
            path = Path(fn)
        try:
            self.session.save(path)
        except (PosetraceError, OSError) as exc:
            self._refused(exc, "Not saved")
            return False
        self.refresh_title()
        self.say(f"saved {path}", 5000)
        return True

    def open_session(self, path: str | None = None) -> None:
        """Open a saved session (asking first whether to save the open one's unsaved
        work); a newer autosave beside it is offered for recovery."""
        w = self.window
        if path is None:
            path = dialogs.open_file(w, "Open session", SESSION_FILTER)
        if not path or not self.confirm_unsaved():
            return
        try:
            s = None
            if Session.has_recovery(path):
                ans = dialogs.question(
                    w,
                    "Recover unsaved work?",
                    f"{path} has unsaved changes from a session that did not close "
                    f"(its autosave, {Session.autosave_path(path).name}, is newer). "
                    "Recover them? No opens the saved file and deletes the autosave.",
                    ("yes", "no", "cancel"),
                )
                if ans == "cancel":  # closing the question drops nothing
                    self.say(f"{path} not opened; its autosave is kept")
                    return
                if ans == "yes":
                    s = Session.recover(path, self.workspace.character)
                else:  # dropped once the saved file is read: it is not offered again
                    s = Session.load(path, self.workspace.character)
                    w.guard(Session.drop_recovery, path)
            if s is None:
                s = Session.load(path, self.workspace.character)
        except (PosetraceError, OSError) as exc:
            self._refused(exc, "Cannot open")
            return
        self.set_session(s)
        # missing photos: marked as their rows are shown, counted in the background
        # (photos_checked)
        self.say(f"opened {path}: {len(s.items):,} photo(s)", 15_000)

    def set_session(self, s: Session) -> None:
        """Show session ``s`` (the old one's Solve all stops; its late results are
        ignored)."""
        self.stop_batch()  # the old session's photos
        self.workspace.replace_session(s)
        self.window.detect.follow_session(s)  # on-open detection listens to the new session
        self.searches.new_generation()
        self.refresh_photos()
        if s.items:
            self.select_photo(s.current if s.current is not None else 0)
        else:
            self.show_blank()
        self.refresh_title()

    def autosave(self) -> None:
        self.store_current()
        if self.session.path is not None and self.session.dirty:
            self.window.guard(self.session.autosave)

    def confirm_unsaved(self) -> bool:
        """Before the session is replaced or the window closes: unsaved work asks Save
        / Discard / Cancel (the autosave keeps it meanwhile).  False: stay."""
        self.store_current()
        s = self.session
        # an unsaved session with no photo has nothing to lose; a saved one emptied
        # of its photos has (the removals)
        if not (s.dirty and (s.items or s.path is not None)):
            return True
        name = s.path.name if s.path else "The session"
        ans = dialogs.question(
            self.window,
            "Unsaved changes",
            f"{name} has unsaved changes. Save them first?",
            ("save", "discard", "cancel"),
        )
        if ans == "cancel":
            self.say("kept open: the session is not saved")
            return False
        if ans == "discard":  # its autosave goes with it: the next open offers nothing
            self.window.guard(s.discard_autosave)
            return True
        return self.save_session()

    # ------------------------------------------------------------------ files in and out
    def export_bvh(self, path: str | None = None) -> None:
        """The pose on screen as BVH."""
        if path is None:
            index = self.workspace.index
            stem = Path(self.session.items[index].image).stem if index is not None else "pose"
            # beside the session, else beside the photo (not wherever posetrace started)
            if self.session.path is not None:
                folder = Path(self.session.path).parent
            elif index is not None:
                folder = self.session.resolve_image(index).parent
            else:
                folder = Path.home()
            suggested = str(folder / f"{stem}.bvh")
            path = dialogs.save_file(self.window, "Export BVH", suggested, "BVH (*.bvh)")
        if not path:
            return
        placement = settings.export_placement()
        try:
            self.workspace.posing.export_bvh(path, placement=placement)
        except (PosetraceError, OSError) as exc:
            self._refused(exc, "Not exported")
            return
        self.say(f"exported {path} ({PLACEMENT_WORDS[placement]})", 5000)

    def export_all(self, folder: str | None = None) -> list[Path]:
        """One BVH per posed photo of the session (File menu; also ``posetrace session
        export``)."""
        self.store_current()
        if not self.session.progress()["posed"]:
            self.say(
                "no posed photo to export yet: a photo is posed once 4 or more body "
                "points are placed (or after Solve all photos)"
            )
            return []
        if folder is None:
            folder = dialogs.open_folder(self.window, "Export all posed photos to")
        if not folder:
            return []
        placement = settings.export_placement()
        try:
            written = self.session.export_bvhs(folder, placement=placement)
        except (PosetraceError, OSError) as exc:
            self._refused(exc, "Not exported")
            return []
        n_left = len(self.session.items) - len(written)
        self.say(
            f"exported {len(written)} BVH files to {folder}, {PLACEMENT_WORDS[placement]} "
            f"({n_left} photos not posed)"
        )
        return written

    def set_export_placement(self, camera: bool) -> None:
        """File > Export in the photo camera's place (remembered): where Export BVH and
        Export all put the pose from now on."""
        placement = "camera" if camera else "floor"
        settings.set_export_placement(placement)
        self.say(f"BVH exports from now on: {PLACEMENT_WORDS[placement]}")

    def import_keypoints(self, path: str | None = None) -> None:
        """Detector keypoints (COCO or OpenPose JSON, a file or a folder) become clicks
        on the matching photos (``posetrace session import-keypoints``)."""
        from core.photo.keypoints import import_keypoints

        ws = self.workspace
        if not self.session.items:
            self.say("no photos yet: open the photos first, then import their keypoints")
            return
        if path is None:
            path = dialogs.open_file(self.window, "Import keypoints", JSON_FILTER)
        if not path:
            return
        self.store_current()
        try:
            report = import_keypoints(self.session, path)
        except (PosetraceError, OSError) as exc:
            self._refused(exc, "Not imported")
            return
        for k in report.imported:  # photos opened earlier are rebuilt from the session
            if k != ws.index:
                ws.forget(k)
        if ws.index in report.imported:  # the open photo: one undoable edit
            self.window.guard(
                ws.posing.replace_constraints,
                self.session.items[ws.index].constraints,
                "import keypoints",
            )
        self.refresh_photos()
        if report.imported:
            self.solve_all(only=sorted(report.imported))  # every imported photo, on the worker
        parts = [f"keypoints imported for {len(report.imported)} photo(s)"]
        for what, names in (
            ("with no photo", report.unmatched),
            ("naming several photos", report.ambiguous),
            ("with nobody detected", report.empty),
        ):
            if names:
                parts.append(f"{len(names)} {what}: {', '.join(map(str, names[:3]))}")
        self.say("; ".join(parts), 15_000)

    # ------------------------------------------------------------------ Solve all
    def solve_all(self, only: list[int] | None = None) -> int:
        """Solve every photo of the session that has clicks and is not skipped, in the
        search process (as ``posetrace session solve``); returns how many were queued.
        The open photo's result is offered to it like any background search (dropped if
        the user edits it meanwhile); the others are stored in the session."""
        self.store_current()
        n = self.searches.solve(plan_batch(self.workspace, only))
        bar = self.window.statusBar()
        if not n:
            bar.showMessage("nothing to solve: no photo has clicks yet", 8000)
        else:
            bar.showMessage(f"solving {n} photo(s) in the background…")
        return n

    def stop_batch(self) -> bool:
        """Drop Solve all's queued photos; whether there were any."""
        if self.searches.stop_batch():
            self.batch_finished()
            return True
        return False

    def stop_solve_all(self) -> None:
        if self.stop_batch():
            self.say("Solve all stopped (the photo being solved finishes)")
        elif self.searches.batch_running():
            self.say("Solve all: the last photo is being solved; it finishes")
        else:
            self.say("Solve all is not running")

    def batch_finished(self) -> None:
        self.window.statusBar().showMessage(f"solved; {self.session.progress()}", 10_000)
        self.refresh_photos()

    # ------------------------------------------------------------------ search answers
    def search_answered(self, request: SearchRequest, out: Any) -> None:
        """An edit's search answered: offered to the open photo, else to the photo the
        user left while it ran (the result is still theirs)."""
        self.searches_done += 1
        w, ws = self.window, self.workspace
        if isinstance(out, Exception):
            w.show_error(out, "Background search failed")
            return
        if ws.posing.offer(request, out):
            w.pose_feedback.refresh_status()
            self.store_current()
            w.pose_feedback.say_warnings(out, "the background search")
            return
        try:
            k = ws.offer_elsewhere(request, out)
        except PosetraceError as exc:
            w.show_error(exc)
            k = -1
        if k is not None:
            self.refresh_photos()

    def batch_answered(self, i: int, request: SearchRequest, out: Any) -> None:
        """Solve all's answer for photo ``i`` (of this session: older ones are dropped
        by the scheduler)."""
        w, ws = self.window, self.workspace
        if isinstance(out, Exception):
            w.show_error(PosetraceError(f"{Path(self.session.items[i].image).name}: {out}"))
        elif i == ws.index:
            # the open photo: offered like an edit's search, unless edited meanwhile
            mine = ws.posing.search_request()
            if mine is not None and mine.constraints == request.constraints:
                self.search_answered(mine, out)
        else:
            try:
                taken = ws.take_batch_result(i, request, out)  # with its figure
            except PosetraceError as exc:
                w.show_error(exc)
                taken = True
            if taken:
                self.refresh_photos()
                self.refresh_title()
        left = self.searches.batch_pending()
        if left:
            w.statusBar().showMessage(f"solving: {left} photo(s) left…")
        else:
            self.batch_finished()


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):  # e.g. a name too long for this file system
        return False


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except (OSError, ValueError):
        return False
