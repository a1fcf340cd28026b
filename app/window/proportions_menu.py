"""The window's Proportions menu: the photo's figure (a preset), Fit proportions, a fit
on demand, and the preset new photos get.

Qt only displays and forwards: every action is a :class:`~core.annotate.posing.Posing` or
:class:`~core.annotate.session.Session` call (``set_preset``, ``set_fit_proportions``,
``fit_proportions``, ``set_default_proportions``), each a ``QAction`` in the menu (so
the window's every-action test triggers them), slots taking Qt's ``checked``.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtGui import QAction, QActionGroup

from core.body.proportions import PRESETS, Proportions
from core.errors import PosetraceError

#: Menu labels of the presets.
LABELS = {"adult": "Adult", "child": "Child", "heroic": "Heroic", "chibi": "Figurine (chibi)"}


class ProportionsMenu:
    """Adds the menu to ``window`` (a :class:`app.window.main_window.MainWindow`) and keeps its
    checks in step with the open photo (refreshed whenever the menu opens, and after
    each of its actions)."""

    def __init__(self, window: Any) -> None:
        self.window = window
        bar = window.menuBar()
        menu = bar.addMenu("P&roportions")
        help_menu = getattr(window, "menus", {}).get("help")
        if help_menu is not None:  # Help stays last
            bar.insertMenu(help_menu.menuAction(), menu)
        self.menu = menu
        self.preset_actions: dict[str, QAction] = {}
        group = QActionGroup(menu)
        for name in PRESETS:
            heads = Proportions.from_preset(name).heads_tall(window.character)
            a = QAction(f"{LABELS.get(name, name)} ({heads:.1f} heads)", menu, checkable=True)
            a.setObjectName(f"action_preset_{name}")
            a.setToolTip(f"{PRESETS[name].description}: this photo's figure")
            a.triggered.connect(lambda checked=False, n=name: self.set_preset(n))
            group.addAction(a)
            menu.addAction(a)
            self.preset_actions[name] = a
        menu.addSeparator()
        self.fit = QAction("Fit proportions", menu, checkable=True)
        self.fit.setObjectName("action_fit_proportions")
        self.fit.setToolTip(
            "Solve the body's proportions with the pose from the clicks (kept fixed while "
            "dragging, refitted on release)"
        )
        self.fit.triggered.connect(lambda checked=False: self.set_fit(checked))
        menu.addAction(self.fit)
        self.fit_now = QAction("Fit proportions now", menu)
        self.fit_now.setObjectName("action_fit_proportions_now")
        self.fit_now.setToolTip("Fit the proportions to the clicks once (undoable)")
        self.fit_now.triggered.connect(lambda checked=False: self.fit_once())
        menu.addAction(self.fit_now)
        menu.addSeparator()
        default = menu.addMenu("New photos' figure")
        self.default_actions: dict[str | None, QAction] = {}
        dgroup = QActionGroup(default)
        for name in (None, *PRESETS):
            label = "None (the standard adult)" if name is None else LABELS.get(name, name)
            a = QAction(label, default, checkable=True)
            a.setObjectName(f"action_default_figure_{name or 'none'}")
            a.triggered.connect(lambda checked=False, n=name: self.set_default(n))
            dgroup.addAction(a)
            default.addAction(a)
            self.default_actions[name] = a
        menu.aboutToShow.connect(self.refresh)
        window.actions.update(
            {f"preset_{n}": a for n, a in self.preset_actions.items()}
            | {"fit_proportions": self.fit, "fit_proportions_now": self.fit_now}
        )
        self.refresh()

    # ------------------------------------------------------------------ slots
    def _edit(self, fn, *args, done: str = "") -> None:
        w = self.window
        try:
            fn(*args)
        except PosetraceError as exc:
            w.show_error(exc)
        else:
            w.searches.start()  # the thorough search, as after any edit
            p = w.posing.proportions
            fit = ", Fit proportions" if p.fit else ""
            w.statusBar().showMessage(
                f"{done}figure: {LABELS.get(p.preset, p.preset)}{fit}, "
                f"{p.heads_tall(w.character):.1f} heads tall",
                5000,
            )
        self.refresh()

    def set_preset(self, name: str) -> None:
        """The open photo's figure: a preset (its own Fit proportions default)."""
        self._edit(self.window.posing.set_preset, name)

    def set_fit(self, on: bool) -> None:
        self._edit(self.window.posing.set_fit_proportions, bool(on))

    def fit_once(self) -> None:
        if not self.window.posing.cset.enabled():
            self.window.statusBar().showMessage(
                "Fit proportions: no clicks yet (drag body points onto the photo first)", 5000
            )
            return
        self._edit(self.window.posing.fit_proportions, done="fitted: ")

    def set_default(self, name: str | None) -> None:
        """The figure photos opened from now on get (stored in the session)."""
        p = None if name is None else Proportions.from_preset(name)
        try:
            self.window.session.set_default_proportions(p)
        except PosetraceError as exc:
            self.window.show_error(exc)
        else:
            label = "the standard adult" if name is None else LABELS.get(name, name)
            self.window.statusBar().showMessage(f"photos opened from now on: {label}", 5000)
        self.refresh()

    # ------------------------------------------------------------------ display
    def refresh(self) -> None:
        p = self.window.posing.proportions
        for name, a in self.preset_actions.items():
            a.setChecked(name == p.preset)
        self.fit.setChecked(p.fit)
        d = self.window.session.proportions
        for name, a in self.default_actions.items():
            a.setChecked(name == (None if d is None else d.preset))
