"""What the window remembers between runs (QSettings, the platform's own place for an
application's preferences): where exported BVH files stand, and the window's size, its
docks and toolbar.

Tests never touch the user's: ``tests/conftest.py`` points QSettings at a temporary
folder of each test's own.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import QByteArray, QSettings, QSize

#: ``"floor"``: BVH exports stand on the floor over the origin (what Blender and
#: retargeting tools expect); ``"camera"``: where the photo's camera sees the pose
#: (``core.retarget.export.PLACEMENTS``)
EXPORT_PLACEMENT = "export/placement"
GEOMETRY = "window/geometry"
STATE = "window/state"
#: bumped when the docks or toolbars change, so an older saved layout is not applied
#: to widgets it does not know (QMainWindow.restoreState refuses another version)
STATE_VERSION = 1
#: the window's first size when nothing is remembered, shrunk to the screen
DEFAULT_SIZE = QSize(1400, 860)


def export_placement() -> str:
    """Where Export BVH and Export all put the pose (default: on the floor)."""
    v = QSettings().value(EXPORT_PLACEMENT, "floor", type=str)
    return v if v in ("floor", "camera") else "floor"


def set_export_placement(placement: str) -> None:
    if placement not in ("floor", "camera"):
        raise ValueError(f"placement must be floor or camera, got {placement!r}")
    QSettings().setValue(EXPORT_PLACEMENT, placement)


def first_size(available: QSize) -> QSize:
    """The window's size on a first start: :data:`DEFAULT_SIZE`, or the screen's
    available area less a margin for the window frame when that is smaller (on a
    1366x768 screen the default reached below the bottom edge, the status bar off it)."""
    return QSize(
        min(DEFAULT_SIZE.width(), available.width() - 16),
        min(DEFAULT_SIZE.height(), available.height() - 40),
    )


def save_layout(window: Any) -> None:
    """The window's geometry (size, place, maximized) and its docks' and toolbar's
    state (where each is, its size, shown or hidden, floating)."""
    s = QSettings()
    s.setValue(GEOMETRY, window.saveGeometry())
    s.setValue(STATE, window.saveState(STATE_VERSION))


def restore_layout(window: Any) -> bool:
    """Put back what :func:`save_layout` kept; whether a saved geometry was applied
    (False on a first start: the caller sizes the window). Qt moves a geometry saved
    on a larger or another screen onto this one."""
    s = QSettings()
    geometry, state = s.value(GEOMETRY), s.value(STATE)
    if isinstance(state, QByteArray):
        window.restoreState(state, STATE_VERSION)
    return isinstance(geometry, QByteArray) and bool(window.restoreGeometry(geometry))
