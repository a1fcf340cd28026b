"""A live panel of what the solver is doing, drawn with pyqtgraph: the energy's terms
(each one's share of the total) and every constraint's |residual| / sigma as bars,
green within sigma, amber within 3 sigma, red beyond; dashed lines at 1 and 3 sigma.

Updated on every mouse move of a drag: :meth:`SolverPanel.show_values` only moves the
bars (names change only when the constraints do), ``posetrace bench panel`` times it.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtGui import QFontMetrics
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from core.solve.feedback import OK_RATIO, WARN_RATIO, Residual

#: a row's height (its name in the 8 pt font, 11 px, with a gap) and a plot's axis
#: and margins around its rows
ROW_PX = 15
PLOT_FRAME_PX = 40
#: bars past this many sigmas are drawn at it (the label keeps the true value)
RATIO_CAP = 10.0
_BRUSHES = {
    "ok": pg.mkBrush(30, 150, 60),
    "warn": pg.mkBrush(215, 140, 0),
    "bad": pg.mkBrush(210, 40, 40),
    "off": pg.mkBrush(170, 170, 170),
}
TERM_WORDS = {
    "prior": "prior (unnaturalness)",
    "point2d": "2D points",
    "point3d": "3D points",
    "fixed": "pins",
    "distance2d": "2D distances",
    "distance3d": "3D distances",
    "orientation2d": "directions",
    "orientation3d": "turned joints",
    "direction3d": "detector's depths",
    "proportions": "proportions (unlikeliness)",
}


def _small_font():
    from PySide6.QtGui import QFont

    f = QFont()
    f.setPointSizeF(8.0)
    return f


class SolverPanel(QWidget):
    """See the module docstring."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        pg.setConfigOptions(antialias=False, background="w", foreground="k")
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.setSpacing(0)
        self.energy_plot = pg.PlotWidget()
        self.residual_plot = pg.PlotWidget()
        self.energy_plot.setObjectName("energy")
        self.residual_plot.setObjectName("residuals")
        for plot, title in (
            (self.energy_plot, "energy terms, % of the total"),
            (self.residual_plot, "|residual| / sigma, per constraint"),
        ):
            # the title above the plot, wrapped: as pyqtgraph's own title it set the
            # plot's least width (a 270 px dock clipped the bars and the axis)
            label = QLabel(title)
            label.setAlignment(Qt.AlignCenter)
            label.setWordWrap(True)
            label.setFont(_small_font())
            label.setStyleSheet("background: white; color: black;")
            lay.addWidget(label)
            plot.setMenuEnabled(False)
            plot.setMouseEnabled(x=False, y=False)
            plot.hideButtons()
            plot.getPlotItem().invertY(True)  # the first row on top, as in the list
            left = plot.getAxis("left")
            left.setWidth(150)  # room for the names; the plots line up
            left.setStyle(tickFont=_small_font(), hideOverlappingLabels=False)  # every name
            plot.getAxis("bottom").setStyle(tickFont=_small_font())
            plot.setMinimumWidth(200)  # not pyqtgraph's larger hint: the dock decides
            lay.addWidget(plot)
        self.residual_plot.getAxis("left").setTicks([[]])  # no rows, no numbers to crowd
        self._fit_rows(self.energy_plot, 1)
        self._fit_rows(self.residual_plot, 0)
        self.setMinimumWidth(200)
        self.energy_plot.setXRange(0, 100, padding=0.02)
        self.residual_plot.setXRange(0, RATIO_CAP, padding=0.02)
        no_pen = pg.mkPen(None)
        self._energy_bars = pg.BarGraphItem(
            x0=[], y=[], width=[], height=0.7, brush="#5577aa", pen=no_pen
        )
        self._bars = pg.BarGraphItem(x0=[], y=[], width=[], height=0.7, pen=no_pen, brushes=[])
        self.energy_plot.addItem(self._energy_bars)
        self.residual_plot.addItem(self._bars)
        for v, style in ((OK_RATIO, "g"), (WARN_RATIO, "r")):
            line = pg.InfiniteLine(v, angle=90, pen=pg.mkPen(style, width=1, style=Qt.DashLine))
            self.residual_plot.addItem(line)
        self._names: tuple = ()
        self._terms: tuple = ()
        #: what the last update showed (tests read it): name -> (ratio, level)
        self.shown: dict[str, tuple[float, str]] = {}
        self.shown_terms: dict[str, float] = {}

    @staticmethod
    def _fit_rows(plot, rows: int) -> None:
        """Room for every row's name (they overlapped, smeared, in a short dock): the
        energy plot as tall as its rows, the residual plot at least that tall (the
        window's dock scrolls beyond)."""
        need = PLOT_FRAME_PX + ROW_PX * max(rows, 2)
        if plot.objectName() == "energy":
            plot.setFixedHeight(need)
        else:
            plot.setMinimumHeight(need)

    def show_values(self, residuals: list[Residual], terms: dict[str, float]) -> None:
        """Move the bars to these residuals and energy terms."""
        names = tuple(r.name for r in residuals)
        if names != self._names:  # new labels only when the constraints changed
            self._names = names
            fm = QFontMetrics(_small_font())  # names that fit the axis, elided
            ticks = [(i, fm.elidedText(n, Qt.ElideRight, 140)) for i, n in enumerate(names)]
            self.residual_plot.getAxis("left").setTicks([ticks])
            self.residual_plot.setYRange(-0.6, max(len(names), 1) - 0.4, padding=0)
            self._fit_rows(self.residual_plot, len(names))
        ratio = np.array([r.ratio if np.isfinite(r.ratio) else RATIO_CAP for r in residuals])
        self._bars.setOpts(
            x0=np.zeros(len(residuals)),
            y=np.arange(len(residuals)),
            width=np.minimum(ratio, RATIO_CAP),
            height=0.7,
            brushes=[_BRUSHES[r.level] for r in residuals],
        )
        self.shown = {r.name: (float(r.ratio), r.level) for r in residuals}
        keys = tuple(k for k in terms if k != "prior") + (("prior",) if "prior" in terms else ())
        if keys != self._terms:
            self._terms = keys
            ticks = [(i, TERM_WORDS.get(k, k)) for i, k in enumerate(keys)]
            self.energy_plot.getAxis("left").setTicks([ticks])
            self.energy_plot.setYRange(-0.6, max(len(keys), 1) - 0.4, padding=0)
            self._fit_rows(self.energy_plot, len(keys))
        vals = np.array([max(float(terms[k]), 0.0) for k in keys])
        total = float(vals.sum())
        share = 100.0 * vals / total if total > 0 else np.zeros(len(keys))
        self._energy_bars.setOpts(
            x0=np.zeros(len(keys)), y=np.arange(len(keys)), width=share, height=0.7
        )
        self.shown_terms = {k: float(terms[k]) for k in keys}
