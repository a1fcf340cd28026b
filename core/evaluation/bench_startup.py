"""``posetrace bench startup``: what a ``posetrace`` process costs besides its work.

Runs ``posetrace --version`` and a one-photo ``posetrace solve`` (the shipped mannequin
photo's 14 joints, projected from its true pose) as a user's script would, each in a
fresh process, and subtracts the solve's own time (the ``seconds`` of its JSON result)
from the solve command's wall time: ``overhead_s`` is imports, the prior's loading and
the compiled kernels' loading. Medians of ``repeats`` runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


def constraint_file(path: Path) -> Path:
    """The mannequin photo's 14 clicked joints as a constraint set file."""
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.geometry.camera import PinholeCamera
    from core.resources import resource_path
    from core.solve.constraints import ConstraintSet, Point2D

    ch = default_character()
    d = json.loads(Path(resource_path("photos/mannequin_kick.json")).read_text())
    cam = PinholeCamera.from_dict(d["camera"])
    names = list(PHOTO_JOINTS)
    y = cam.project(K.point_positions(ch, np.array(d["pose"]), K.compile_points(ch, names)))
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cs.extend(
        [
            Point2D(point=n, target=(float(v[0]), float(v[1])), camera="photo")
            for n, v in zip(names, y, strict=True)
        ]
    )
    cs.save(path)
    return path


def _wall(cmd: list[str], code: str | None = None) -> float:
    env = dict(os.environ) | ({"PYTHONPATH": code} if code else {})
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {out.stderr.strip()[-2000:]}")
    return wall


def measure(cons: Path, res: Path, repeats: int, code: str | None = None) -> dict:
    """Medians of ``repeats`` runs of the posetrace in source tree ``code`` (default:
    this one)."""
    from core.evaluation.bench_batch import posetrace_command

    exe = posetrace_command()
    version, total, solve = [], [], []
    _wall([*exe, "solve", str(cons), "--json", str(res)], code)  # caches warm, as a user's
    for _ in range(repeats):
        version.append(_wall([*exe, "--version"], code))
        total.append(_wall([*exe, "solve", str(cons), "--json", str(res)], code))
        solve.append(float(json.loads(res.read_text())["seconds"]))
    over = np.array(total) - np.array(solve)
    return {
        "version_s": round(float(np.median(version)), 3),
        "solve_total_s": round(float(np.median(total)), 3),
        "solve_s": round(float(np.median(solve)), 3),
        "overhead_s": round(float(np.median(over)), 3),
    }


def run(repeats: int = 5, baseline: str | None = None) -> dict:
    """The bench's JSON; ``baseline``: an older posetrace source tree measured in the
    same run (``baseline``: its four numbers), runs of the two interleaved."""
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        cons = constraint_file(Path(tmp) / "c.json")
        res = Path(tmp) / "r.json"
        out: dict = {}
        base = []
        for _ in range(repeats):  # interleaved: the machine's load falls on both alike
            if baseline:
                base.append(measure(cons, res, 1, baseline))
            out.setdefault("runs", []).append(measure(cons, res, 1))
    keys = ("version_s", "solve_total_s", "solve_s", "overhead_s")
    med = {k: round(float(np.median([r[k] for r in out["runs"]])), 3) for k in keys}
    result = med | {"repeats": repeats}
    if baseline:
        result["baseline"] = {k: round(float(np.median([r[k] for r in base])), 3) for k in keys}
    result["conditions"] = {
        "cores": os.cpu_count(),
        "load_avg": [round(v, 2) for v in os.getloadavg()],
        "date": time.strftime("%Y-%m-%d"),
    }
    return result
