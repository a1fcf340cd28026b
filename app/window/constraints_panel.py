"""The constraint list: one row per constraint in words a person reads, its current
residual in its own unit coloured by how far it is from its sigma, its sigma
(double-click to edit); the constraints a sketch made are one row under their sketch,
expandable.

The panel only shows what :mod:`core.solve.feedback` computes and forwards edits as
signals; the window turns them into :class:`core.annotate.posing.Posing` calls.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, Qt, Signal
from PySide6.QtGui import QBrush, QColor
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHeaderView,
    QToolTip,
    QTreeWidget,
    QTreeWidgetItem,
)

from core.solve.feedback import OK_RATIO, WARN_RATIO, Residual, sigma_in_units, sketch_name

#: the residual column's colours by level
LEVEL_COLOURS = {
    "ok": QColor(30, 150, 60),
    "warn": QColor(215, 140, 0),
    "bad": QColor(210, 40, 40),
    "off": QColor(140, 140, 140),
}
LEVEL_WORDS = {
    "ok": f"within its sigma (≤ {OK_RATIO:g} σ)",
    "warn": f"within {WARN_RATIO:g} sigma",
    "bad": f"more than {WARN_RATIO:g} sigma off",
    "off": "disabled",
}
ID_ROLE = Qt.UserRole
NAME, RESIDUAL, SIGMA = 0, 1, 2


class ConstraintsPanel(QTreeWidget):
    """See the module docstring."""

    #: (constraint id, on) the user ticked or unticked a constraint
    enabled_changed = Signal(str, bool)
    #: (constraint id, text typed) a new sigma, in the column's unit
    sigma_edited = Signal(str, str)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setColumnCount(3)
        self.setHeaderLabels(["constraint", "residual", "sigma"])
        # fixed widths: sizing a column to its contents measures every row on every
        # change, 0.3 ms per residual while dragging
        head = self.header()
        head.setStretchLastSection(False)
        head.setSectionResizeMode(NAME, QHeaderView.Stretch)
        fm = self.fontMetrics()
        for col, sample in ((RESIDUAL, "888.8 px"), (SIGMA, "88.8")):
            head.setSectionResizeMode(col, QHeaderView.Fixed)
            head.resizeSection(col, fm.horizontalAdvance(sample) + 16)
        self.setSelectionMode(QAbstractItemView.ExtendedSelection)
        self.setEditTriggers(QAbstractItemView.NoEditTriggers)  # sigma only: see below
        self.setRootIsDecorated(True)
        self.setUniformRowHeights(True)
        self.itemChanged.connect(self._changed)
        self.itemDoubleClicked.connect(self._double_clicked)
        self._rows: dict[str, QTreeWidgetItem] = {}
        self._sketch_rows: dict[str, QTreeWidgetItem] = {}
        self._residuals: dict[str, Residual] = {}
        self._worst: dict[str, Residual | None] = {}
        self._filling = False
        #: what never_met said about a constraint (shown in its tooltip and in red)
        self.refusals: dict[str, str] = {}

    # ------------------------------------------------------------------ content
    def show_constraints(self, cset, residuals: list[Residual]) -> None:
        """Rebuild the rows (constraints changed); expanded sketches stay expanded."""
        open_sketches = {sid for sid, it in self._sketch_rows.items() if it.isExpanded()}
        self._filling = True
        self.clear()
        self._rows, self._sketch_rows, self._residuals, self._worst = {}, {}, {}, {}
        sketches = {r.get("id"): r for r in cset.sketches}
        by_id = {r.id: r for r in residuals}
        for c in cset:
            r = by_id.get(c.id)
            parent = self.invisibleRootItem()
            if r is not None and r.sketch is not None:
                parent = self._sketch_rows.get(r.sketch)
                if parent is None:
                    parent = QTreeWidgetItem([sketch_name(sketches[r.sketch]), "", ""])
                    parent.setData(NAME, ID_ROLE, f"sketch:{r.sketch}")
                    self.addTopLevelItem(parent)
                    self._sketch_rows[r.sketch] = parent
            it = QTreeWidgetItem([r.name if r else c.label, "", ""])
            # editable: only the sigma column ever opens an editor (_double_clicked)
            it.setFlags(
                Qt.ItemIsEnabled | Qt.ItemIsSelectable | Qt.ItemIsUserCheckable | Qt.ItemIsEditable
            )
            it.setCheckState(NAME, Qt.Checked if c.enabled else Qt.Unchecked)
            it.setData(SIGMA, ID_ROLE, bool(c.enabled))  # what the tick showed last
            it.setData(NAME, ID_ROLE, c.id)
            it.setText(SIGMA, f"{sigma_in_units(c):.3g}")
            unit = r.unit if r else ""
            it.setToolTip(
                SIGMA,
                f"sigma {sigma_in_units(c):.4g} {unit}: double-click to change "
                "(smaller: followed more strictly)",
            )
            parent.addChild(it)
            self._rows[c.id] = it
        for sid in open_sketches & set(self._sketch_rows):
            self._sketch_rows[sid].setExpanded(True)
        self._filling = False
        self.update_residuals(residuals)

    def update_residuals(self, residuals: list[Residual]) -> None:
        """Only the residual column (every mouse move of a drag: no rebuild; colours
        change only with the level, tooltips are made when asked for)."""
        self._filling = True
        self.blockSignals(True)  # no itemChanged per cell
        worst: dict[str, Residual] = {}
        for r in residuals:
            it = self._rows.get(r.id)
            if it is None:
                continue
            self._residuals[r.id] = r
            self._paint(it, r.text, "bad" if r.id in self.refusals else r.level)
            if r.sketch is not None and r.enabled:
                w = worst.get(r.sketch)
                if w is None or r.ratio > w.ratio:
                    worst[r.sketch] = r
        for sid, row in self._sketch_rows.items():
            w = worst.get(sid)
            self._worst[sid] = w
            self._paint(row, "off" if w is None else w.text, "off" if w is None else w.level)
        self.blockSignals(False)
        self._filling = False

    def _paint(self, it: QTreeWidgetItem, text: str, lev: str) -> None:
        it.setText(RESIDUAL, text)
        if it.data(RESIDUAL, Qt.UserRole) != lev:  # Qt calls only when the level moves
            colour = LEVEL_COLOURS[lev]
            it.setForeground(RESIDUAL, QBrush(colour))
            tint = QColor(colour)
            tint.setAlpha(40)
            it.setBackground(RESIDUAL, QBrush(tint))
            it.setData(RESIDUAL, Qt.UserRole, lev)

    def tooltip(self, it: QTreeWidgetItem, column: int) -> str:
        """What hovering a row says (made when asked: the values move every drag)."""
        cid = it.data(NAME, ID_ROLE)
        if isinstance(cid, str) and cid.startswith("sketch:"):
            w = self._worst.get(cid[len("sketch:") :])
            if w is None:
                return "the constraints this sketch made (expand); all disabled"
            return (
                f"the constraints this sketch made (expand); the worst: {w.name}, {w.ratio:.2f} σ"
            )
        r = self._residuals.get(cid)
        if column == SIGMA or r is None:
            return it.toolTip(SIGMA) or ""
        why = self.refusals.get(cid)
        tip = f"{r.name}: {r.text} off; {r.ratio:.2f} σ, {LEVEL_WORDS[r.level]}"
        return tip + (f"\ncan never be met: {why}" if why else "")

    def viewportEvent(self, event) -> bool:
        if event.type() == QEvent.ToolTip:
            it = self.itemAt(event.pos())
            if it is not None:
                col = self.columnAt(event.pos().x())
                QToolTip.showText(event.globalPos(), self.tooltip(it, col), self.viewport())
                return True
        return super().viewportEvent(event)

    # ------------------------------------------------------------------ queries
    def row(self, cid: str) -> QTreeWidgetItem | None:
        return self._rows.get(cid)

    def selected_ids(self) -> list[str]:
        """The selected constraints; a selected sketch row stands for its constraints."""
        out: list[str] = []
        for it in self.selectedItems():
            cid = it.data(NAME, ID_ROLE)
            if isinstance(cid, str) and cid.startswith("sketch:"):
                out += [it.child(k).data(NAME, ID_ROLE) for k in range(it.childCount())]
            elif cid:
                out.append(cid)
        return list(dict.fromkeys(out))

    def id_at(self, pos) -> str | None:
        it = self.itemAt(pos)
        if it is None:
            return None
        cid = it.data(NAME, ID_ROLE)
        if isinstance(cid, str) and cid.startswith("sketch:") and it.childCount():
            return it.child(0).data(NAME, ID_ROLE)  # a sketch: any of its constraints
        return cid

    # ------------------------------------------------------------------ edits
    def _changed(self, it: QTreeWidgetItem, column: int) -> None:
        if self._filling:
            return
        cid = it.data(NAME, ID_ROLE)
        if not cid or cid.startswith("sketch:"):
            return
        if column == NAME:
            on = it.checkState(NAME) == Qt.Checked
            if on != it.data(SIGMA, ID_ROLE):  # the tick changed (not a text or a flag)
                it.setData(SIGMA, ID_ROLE, on)
                self.enabled_changed.emit(cid, on)
        elif column == SIGMA:
            self.sigma_edited.emit(cid, it.text(SIGMA))

    def _double_clicked(self, it: QTreeWidgetItem, column: int) -> None:
        cid = it.data(NAME, ID_ROLE)
        if column == SIGMA and cid and not cid.startswith("sketch:"):
            self.editItem(it, SIGMA)
