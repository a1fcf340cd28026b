"""What a ``posetrace`` process loads: the argument parser every command builds needs no
numpy, and a one-photo ``posetrace solve`` no Qt, MediaPipe, pyrender, scipy.spatial or
numba (OpenCV it does load: the solver's root alignment is its PnP) (``posetrace bench
startup`` measures the time this saves)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "scipy", "numba", "PySide6", "mediapipe", "cv2", "pyrender", "distributed")


def _loaded(code: str) -> list[str]:
    probe = f"import sys\n{code}\nprint(__import__('json').dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", probe],
        env=dict(os.environ) | {"PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_parser_and_version_load_nothing_heavy():
    mods = _loaded("from core.cli.main import build_parser\nbuild_parser()")
    assert [m for m in HEAVY if m in mods] == []


def test_a_one_photo_solve_loads_no_gui_detector_renderer_or_numba(tmp_path):
    from core.body import kinematics as K
    from core.evaluation.bench_startup import constraint_file
    from core.solve.kernels import KERNELS

    # the single-pose kernels compiled ahead of time (core.util.aot; built here if this
    # checkout has none yet, as the first solve would): numba is not needed to solve
    assert K._kern.library() is not None, K._kern.failure
    assert KERNELS.library() is not None, KERNELS.failure
    c = constraint_file(tmp_path / "c.json")
    mods = _loaded(
        "from core.cli.main import main\n"
        f"assert main(['solve', {str(c)!r}, '--json', {str(tmp_path / 'r.json')!r}]) == 0"
    )
    unwanted = ("PySide6", "mediapipe", "pyrender", "scipy.spatial", "distributed", "tqdm")
    unwanted += ("numba", "llvmlite", "scipy.linalg")
    assert [m for m in unwanted if m in mods] == []
