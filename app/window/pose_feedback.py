"""What the window says about the open photo's pose, beside the pose itself: the
constraint list (each residual coloured by its sigma), the solver panel's energy terms
and residual bars, the energy line under the list, Undo / Redo enabled or not, and the
solver's warnings in the status bar.

:meth:`PoseFeedback.posing_changed` is the window's one listener of the open
:class:`~core.annotate.posing.Posing`'s ``changed`` events (the photo and 3D views
listen for themselves): every event name the window reacts to is read there.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PySide6.QtCore import QTimer

from app.window.solver_panel import TERM_WORDS
from core.annotate.posing import Change, Posing
from core.solve.feedback import Feedback

#: While dragging, the residual column and the solver panel are redrawn at most this
#: often (ms): about 15 times a second instead of at every mouse move (the mouse moves
#: faster than anyone reads numbers; ``posetrace bench panel`` times one redraw).
FEEDBACK_MS = 66


class PoseFeedback:
    """The feedback widgets of ``window`` (an ``app.window.main_window.MainWindow``:
    ``constraints``, ``solver_panel``, ``energy_label``, the undo / redo actions) kept
    in step with ``window.posing``."""

    def __init__(self, window: Any) -> None:
        self.window = window
        #: the residuals' model of the open photo's figure
        self.feedback = Feedback(window.character)
        # while dragging, the residuals and the panel follow at most every FEEDBACK_MS;
        # at once otherwise
        self._timer = QTimer(window)
        self._timer.setSingleShot(True)
        self._timer.setInterval(FEEDBACK_MS)
        self._timer.timeout.connect(self.update)
        self._solved = None  # the last solve's result, its warnings said after a drag

    @property
    def posing(self) -> Posing:
        return self.window.posing

    def listen(self, posing: Posing) -> None:
        """``posing`` is the open photo's now: its events come to :meth:`posing_changed`
        (before the views', which it connects ahead of)."""
        posing.changed.connect(self.posing_changed)

    def refresh(self) -> None:
        """Everything shown, for the open posing (another photo was opened)."""
        self.refresh_table()
        self.refresh_status()
        self._refresh_history()

    def posing_changed(self, kind: Change) -> None:
        """The open Posing changed (``kind``: its event, see Posing.changed)."""
        p = self.posing
        if self._timer.isActive() and p.dragging is None:
            self._timer.stop()  # the drag ended: the numbers of its final pose now
            self.update()
        if kind == Change.CONSTRAINTS:
            self.refresh_table()
        elif kind == Change.POSE and p.dragging is not None:
            if not self._timer.isActive():
                self._timer.start()
        elif kind in (Change.POSE, Change.HYPOTHESES, Change.CAMERA):
            self._timer.stop()
            self.update()
        if kind in (Change.CONSTRAINTS, Change.POSE) and p.dragging is None:
            self.window.sessions.store_soon()
        if kind == Change.POSE:  # a drag's last solve is said when the drag has ended
            self._solved = p.result
        if p.dragging is None and self._solved is not None:
            res, self._solved = self._solved, None
            self.say_warnings(res, "the solver")
        if kind != Change.DRAG:  # while dragging only the residuals move (update)
            self.refresh_status()
            self._refresh_history()

    def _refresh_history(self) -> None:
        actions = self.window.actions
        actions["undo"].setEnabled(self.posing.can_undo())
        actions["redo"].setEnabled(self.posing.can_redo())

    def say_warnings(self, res: Any, what: str) -> None:
        """What the solver had to work around (a numerical failure turned into the best
        finite pose, a camera guessed), in the status bar: the pose is shown, but the
        user should know it is a fallback."""
        warnings = list(getattr(res, "warnings", None) or [])
        if warnings:
            more = f" (and {len(warnings) - 2} more)" if len(warnings) > 2 else ""
            self.window.say(f"Note from {what}: " + "; ".join(warnings[:2]) + more, 20_000)

    def update(self) -> None:
        """The residual column and the solver panel for the pose on screen: every
        mouse move of a drag (``posetrace bench panel`` times it)."""
        p = self.posing
        res = self.model().residuals(p.cset, p.x)
        self.window.constraints.update_residuals(res)
        self.window.solver_panel.show_values(res, self.energy_terms(res))

    def model(self) -> Feedback:
        """The residuals' model for the figure on this photo (scaled proportions make
        another character)."""
        if self.feedback.ch is not self.posing.character:
            self.feedback = Feedback(self.posing.character)
        return self.feedback

    def energy_terms(self, res) -> dict[str, float]:
        """The energy's terms: each constraint kind's sum of squared residuals over
        sigma (what the solver minimises) and the prior's excess over its most natural
        pose (taken from the last solve when it is the pose on screen)."""
        from core.solve.feedback import natural_prior_energy

        terms: dict[str, float] = {}
        for r in res:
            if r.enabled:
                terms[r.kind] = terms.get(r.kind, 0.0) + r.ratio**2
        p = self.posing
        if p.result is not None and p.result.x is not None and np.array_equal(p.result.x, p.x):
            prior = p.result.energies.get("prior")
        else:
            prior = p.cset.prior_weight * p.solver.prior_energy(p.x)
        if prior is not None and p.solver.has_density:
            terms["prior"] = prior - p.cset.prior_weight * natural_prior_energy(p.solver)
        return terms

    def refresh_status(self) -> None:
        """The energy line under the constraint list: the last solve's energy and
        terms, and which alternative is shown."""
        p = self.posing
        r = p.result
        if r is None:
            text = "Drag a body point onto the photo to start" if not p.cset.enabled() else ""
        else:
            terms = ", ".join(f"{TERM_WORDS.get(k, k)} {v:.3g}" for k, v in r.energies.items())
            text = (
                f"energy {r.energy:.4g} ({terms}); {r.iterations} iterations in "
                f"{r.seconds * 1e3:.1f} ms, {'converged' if r.converged else r.reason}"
            )
        if len(p.hypotheses) > 1:
            text += f"\nalternative {p.hypothesis_index + 1} of {len(p.hypotheses)} (Tab cycles)"
        self.window.energy_label.setText(text)

    def refresh_table(self) -> None:
        """The constraint list rebuilt (the constraints changed)."""
        from core.solve.feedback import never_met

        p, w = self.posing, self.window
        w.constraints.refusals = {
            c.id: why for c in p.cset if (why := never_met(w.character, c)) is not None
        }
        res = self.model().residuals(p.cset, p.x)
        w.constraints.show_constraints(p.cset, res)
        w.solver_panel.show_values(res, self.energy_terms(res))
