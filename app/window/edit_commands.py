"""The window's commands on the open photo's pose and constraints: Undo / Redo, the
alternatives (Tab), Solve from scratch, Reset, Clear, Remove; the values asked (sigma,
focal length, prior weight, a distance, which limb a stroke is); the context menus of
a body point and of the constraint list; constraints saved and loaded.

Each is a :class:`core.annotate.posing.Posing` call, followed by the thorough search
(:meth:`app.window.search_scheduler.SearchScheduler.start`) and a line in the status
bar saying what was done, or why nothing was.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtWidgets import QMenu

from app.window import dialogs
from app.window.dialogs import JSON_FILTER
from core.annotate.posing import Posing
from core.errors import PosetraceError

#: the limbs a limb sketch can be, with the keys that choose them (also the toolbar's
#: limb box and the menus' order)
LIMB_KEYS = (
    ("left_arm", "Left arm", "1"),
    ("right_arm", "Right arm", "2"),
    ("left_leg", "Left leg", "3"),
    ("right_leg", "Right leg", "4"),
)


class EditCommands:
    """The editing commands of ``window`` (an ``app.window.main_window.MainWindow``) on
    ``window.posing``."""

    def __init__(self, window: Any) -> None:
        self.window = window

    @property
    def posing(self) -> Posing:
        return self.window.posing

    def _search(self) -> None:
        self.window.searches.start()

    def say(self, text: str) -> None:
        self.window.say(text)

    # ------------------------------------------------------------------ history
    def undo(self) -> None:
        label = self.posing.undo_label()
        if self.posing.undo():
            self.window.pose_feedback.refresh_table()
            self._search()
            self.say(f"undone: {label}")
        else:
            self.say("nothing to undo")

    def redo(self) -> None:
        if self.posing.redo():
            self.window.pose_feedback.refresh_table()
            self._search()
            self.say(f"redone: {self.posing.undo_label()}")
        else:
            self.say("nothing to redo")

    # ------------------------------------------------------------------ the pose
    def cycle(self, step: int) -> None:
        """Tab / Shift+Tab: the next or previous alternative of the search."""
        p = self.posing
        if len(p.hypotheses) < 2:
            if not p.determined():
                why = "place at least 4 body points first: then the search looks for them"
            elif self.window.searches.edit_pending(p.token):
                why = "the search is still running"
            elif not p.hypotheses:
                why = "no search result yet; F5 solves again and searches"
            else:
                why = "the search found this one pose only"
            self.say(f"no alternative poses ({why})")
            return
        i = p.cycle_hypothesis(step)
        self.say(f"alternative {i + 1} of {len(p.hypotheses)}")

    def solve_cold(self) -> None:
        if (
            self.window.guard(self.posing.solve, cold=True) is None
            and not self.posing.cset.enabled()
        ):
            self.say("nothing to solve: drag a body point onto the photo first")
            return
        self._search()
        self.say("solved from scratch")

    def reset_pose(self) -> None:
        self.posing.reset_pose()
        self.window.guard(self.posing.solve)
        self.say("pose reset to standing" + (" and solved" if self.posing.cset.enabled() else ""))

    # ------------------------------------------------------------------ constraints
    def clear_constraints(self) -> None:
        n = len(self.posing.cset)
        if not n and not self.posing.cset.sketches:
            self.say("no constraints to clear")
            return
        self.posing.clear()
        self.say(f"cleared {n} constraint(s) (Undo brings them back)")

    def remove_selected(self) -> None:
        """Edit > Remove: the constraints selected in the list."""
        ids = [cid for cid in self.window.constraints.selected_ids() if cid in self.posing.cset]
        if not ids:
            self.say("select a constraint in the Constraints list first")
            return
        names = [self.constraint_name(cid) for cid in ids]
        for cid in ids:
            if cid in self.posing.cset:  # a sketch's constraints go with their sketch
                self.window.guard(self.posing.remove, cid)
        self._search()
        self.say(f"removed {', '.join(names[:3])}" + ("…" if len(names) > 3 else ""))

    def set_last_limb(self, limb: str) -> None:
        """The limb inference picked wrong: the last limb sketch is ``limb``."""
        sketches = [r for r in self.posing.cset.sketches if r.get("kind") == "limb"]
        if not sketches:
            raise PosetraceError("no limb sketch yet: draw one with Sketch limb (L)")
        self.posing.set_sketch_limb(sketches[-1]["id"], limb)
        self._search()
        self.say(f"the last limb sketch is now the {limb.replace('_', ' ')}")

    def constraint_name(self, cid: str) -> str:
        """A constraint's name in words (core.solve.feedback.constraint_name)."""
        from core.solve.feedback import constraint_name

        c = self.posing.cset[cid]
        kinds = {r.get("id"): r.get("kind") for r in self.posing.cset.sketches}
        return constraint_name(self.posing.character, c, kinds.get(c.source))

    def remove_constraint(self, cid: str) -> None:
        label = self.constraint_name(cid)
        self.posing.remove(cid)
        self._search()
        self.say(f"removed {label}")

    def remove_constraints(self, ids: list[str]) -> None:
        for cid in ids:
            if cid in self.posing.cset:
                self.posing.remove(cid)
        self._search()
        self.say(f"removed {len(ids)} constraint(s)")

    def pin(self, name: str) -> None:
        from core.solve.feedback import point_name

        self.posing.pin(name)
        self._search()
        self.say(f"{point_name(self.window.character, name)} pinned where it is in 3D")

    def set_enabled(self, cid: str, on: bool) -> None:
        try:
            self.posing.set_enabled(cid, on)
        finally:
            self.window.pose_feedback.refresh_table()
        self._search()
        self.say(f"{self.constraint_name(cid)} {'enabled' if on else 'disabled'}")

    def sigma_typed(self, cid: str, text: str) -> None:
        """A sigma typed into the constraint list (in the constraint's own unit)."""
        from core.solve.feedback import sigma_from_units

        refresh = self.window.pose_feedback.refresh_table
        try:
            value = float(text)
        except ValueError:
            refresh()
            raise PosetraceError(f"sigma: {text!r} is not a number") from None
        c = self.posing.cset[cid]
        try:
            self.posing.set_sigma(cid, sigma_from_units(c, value))
        finally:
            refresh()  # the value that stands (the new one, or the old)
        self._search()
        self.say(f"sigma of {self.constraint_name(cid)}: {text}")

    def save_constraints(self, path: str | None = None) -> None:
        if path is None:
            path = dialogs.save_file(
                self.window, "Save constraints", "constraints.json", JSON_FILTER
            )
        if path:
            self.posing.save_constraints(path)
            self.say(f"saved {len(self.posing.cset)} constraint(s) to {path}")

    def load_constraints(self, path: str | None = None) -> None:
        if path is None:
            path = dialogs.open_file(self.window, "Load constraints", JSON_FILTER)
        if path:
            self.posing.load_constraints(path)
            self._search()
            self.say(f"loaded {len(self.posing.cset)} constraint(s) from {path}")

    # ------------------------------------------------------------------ context menus
    def _entry(self, menu: QMenu, text: str, fn, *args) -> None:
        """A context-menu entry (run as every action is: ``window.run``)."""
        a = menu.addAction(text)
        a.triggered.connect(lambda checked=False: self.window.run(fn, *args))

    def landmark_menu(self, name: str | None, global_pos, click: str | None = None) -> None:
        """Right-click on a body point (or on a click on a point that is no landmark,
        e.g. a detector's neck): what can be done with it."""
        from core.solve.feedback import point_name

        p, ch = self.posing, self.window.character
        menu = QMenu(self.window)
        add = self._entry
        if click and not name:
            label = point_name(ch, p.cset[click].point)
            menu.setTitle(label)
            add(menu, f"Remove the click on {label}", self.remove_constraint, click)
            add(menu, f"Sigma of {label}…", self.ask_sigma, click)
        else:
            label = point_name(ch, name)
            menu.setTitle(label)
            cid = p.constraint_on(name)
            if cid:
                add(menu, f"Remove the click on {label}", self.remove_constraint, cid)
                add(menu, f"Sigma of {label}…", self.ask_sigma, cid)
            pins = [c.id for c in p.cset if c.kind == "fixed" and c.point == name]
            if pins:
                add(menu, f"Unpin {label}", self.remove_constraints, pins)
            else:
                add(menu, f"Pin {label} in 3D", self.pin, name)
        dialogs.popup_menu(menu, global_pos)

    def constraint_menu(self, pos) -> None:
        """Right-click in the constraint list."""
        panel = self.window.constraints
        cid = panel.id_at(pos)
        if cid is None or cid not in self.posing.cset:
            return
        c = self.posing.cset[cid]
        name = self.constraint_name(cid)
        menu = QMenu(self.window)
        menu.setTitle(name)
        self._entry(menu, f"Remove {name}", self.remove_constraint, cid)
        self._entry(menu, f"Sigma of {name}…", self.ask_sigma, cid)
        self._entry(
            menu, "Disable" if c.enabled else "Enable", self.set_enabled, cid, not c.enabled
        )
        dialogs.popup_menu(menu, panel.viewport().mapToGlobal(pos))

    # ------------------------------------------------------------------ values asked
    def ask_sigma(self, cid: str) -> None:
        from core.solve.feedback import UNITS, sigma_from_units, sigma_in_units

        c = self.posing.cset[cid]
        name, unit = self.constraint_name(cid), UNITS.get(c.kind, "")
        v = dialogs.get_number(
            self.window,
            "Sigma",
            f"Sigma of {name} in {unit} (smaller: followed more strictly):",
            sigma_in_units(c),
            1e-3,
            1e4,
            3,
        )
        if v is not None:
            self.posing.set_sigma(cid, sigma_from_units(c, v))
            self._search()
            self.say(f"sigma of {name}: {v:g} {unit}")

    def ask_focal(self) -> None:
        f = dialogs.get_number(
            self.window,
            "Focal length",
            "Focal length (pixels):",
            self.posing.camera.focal,
            10,
            1e6,
            1,
        )
        if f is not None:
            self.posing.set_focal(f)
            self._search()
            self.say(f"focal length {f:g} px")

    def ask_prior_weight(self) -> None:
        w = dialogs.get_number(
            self.window,
            "Prior weight",
            "Weight of the pose prior (0: plain IK; larger: more natural, looser fit):",
            self.posing.cset.prior_weight,
            0.0,
            100.0,
            2,
        )
        if w is not None:
            self.posing.set_prior_weight(w)
            self._search()
            self.say(f"prior weight {w:g}")

    def ask_limb(self, stroke) -> None:
        """A limb stroke far from every limb of the figure (a fresh photo): which limb
        it is, asked, not refused; the answer also becomes the tool's limb (keys 1-4
        change it)."""
        labels = [label.lower() for _, label, _ in LIMB_KEYS]
        ans = dialogs.get_item(
            self.window,
            "Which limb?",
            "This stroke is far from the figure's limbs. Which limb did you draw?",
            labels,
            0,
        )
        if ans is None:
            self.say("limb sketch dropped (keys 1-4 choose the limb before drawing)")
            return
        limb = LIMB_KEYS[labels.index(ans)][0]
        self.posing.sketch_limb(stroke, limb)
        self.window.choose_limb(limb)
        self.window.photo.drag_finished()
        self.say(f"sketched the {ans}; the next strokes are the {ans} too (1-4 change it)")

    def ask_distance(self, a: str, b: str) -> None:
        now = self.posing.pixel_distance(a, b)
        d = dialogs.get_number(
            self.window,
            "Distance",
            f"Distance {a} – {b} in the photo (pixels):",
            round(now, 1),
            0,
            1e6,
            1,
        )
        if d is not None:
            self.window.guard(self.posing.add_distance2d, a, b, d)
            self._search()
