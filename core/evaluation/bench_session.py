"""``posetrace bench session``: what one photo's update costs as a session grows.

A batch step (``session solve`` / ``session detect``, the window's autosave) changes one
photo and makes it durable: :meth:`Session.update_item` then :meth:`Session.save`. This
bench builds sessions of N photos (each with the 28 clicks and the pose of a real
annotated photo: 24 landmarks and 4 spine joints projected from the shipped mannequin's
pose through its camera) and, in a fresh process per file, times the open and that
update on random photos, and reads the process's peak resident memory.

Two stores are measured in the same run: the session file that ``session new`` writes
for a name without ``.json`` (``sizes``) and the JSON file rewritten whole on every save
(``baseline_json``, the only store before the SQLite one). The JSON store is measured up
to ``json_max`` photos only: a JSON session of more than
:data:`core.limits.MAX_SESSION_ITEMS` photos cannot be opened, and its saves grow with N.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from core.limits import MAX_SESSION_ITEMS
from core.util.memory import peak_rss_kb

SPINE = ("lclavicle", "rclavicle", "lowerback", "upperback")


def template_item(ch) -> dict:
    """One photo's item: 28 clicks and a pose of the shipped mannequin photo."""
    from core.body import kinematics as K
    from core.body.skeleton import LANDMARKS
    from core.geometry.camera import PinholeCamera
    from core.resources import resource_path
    from core.solve.constraints import ConstraintSet, Point2D

    d = json.loads(Path(resource_path("photos/mannequin_kick.json")).read_text())
    x = np.array(d["pose"], float)
    cam = PinholeCamera.from_dict(d["camera"])
    names = list(LANDMARKS) + list(SPINE)
    y = cam.project(K.point_positions(ch, x, K.compile_points(ch, names)))
    cs = ConstraintSet(ch, cameras={"photo": cam})
    cs.extend(
        [
            Point2D(point=n, target=(float(v[0]), float(v[1])), camera="photo")
            for n, v in zip(names, y, strict=True)
        ]
    )
    return {
        "image": "",
        "status": "posed",
        "note": "",
        "pose": [float(v) for v in x],
        "constraints": cs.to_dict(),
    }


def write_json(path: Path, item: dict, n: int) -> None:
    """A version-2 JSON session of ``n`` copies of ``item`` (images ``photos/pNNNNNN.jpg``),
    written as :meth:`Session.save` writes it (``indent=1``)."""
    from core.annotate.session import FORMAT, FORMAT_VERSION

    items = [dict(item, image=f"photos/p{i:07d}.jpg") for i in range(n)]
    doc = {"format": FORMAT, "version": FORMAT_VERSION, "current": 0, "items": items}
    path.write_text(json.dumps(doc, indent=1) + "\n")


def write_store(path: Path, item: dict, n: int) -> None:
    """The same session in the SQLite store (bulk insert: a benchmark's builder)."""
    from core.annotate.store import SessionStore

    with SessionStore.create(path) as st:
        st.insert_raw(dict(item, image=f"photos/p{i:07d}.jpg") for i in range(n))


def measure(path: str, updates: int, seed: int = 0) -> dict:
    """In this (fresh) process: open ``path``, then ``updates`` times change one random
    photo (pose, status, note) and save. Seconds and MB."""
    from core.annotate.session import Session

    t = time.perf_counter()
    s = Session.load(path)
    open_s = time.perf_counter() - t
    rng = np.random.default_rng(seed)
    n = len(s)
    pose = np.zeros(s.character.n_pose)
    times = []
    for k, i in enumerate(rng.choice(n, size=min(updates, n), replace=False)):
        pose[6] = 0.01 * k
        t = time.perf_counter()
        s.update_item(int(i), pose=pose, status="posed", note=f"update {k}")
        s.save()
        times.append(time.perf_counter() - t)
    ms = 1e3 * np.array(times)
    return {
        "photos": n,
        "updates": len(times),
        "update_ms_median": round(float(np.median(ms)), 3),
        "update_ms_p95": round(float(np.percentile(ms, 95)), 3),
        "open_s": round(open_s, 4),
        "rss_mb": round(peak_rss_kb() / 1024, 1),
        "file_mb": round(_file_bytes(Path(path)) / 2**20, 1),
    }


def _file_bytes(p: Path) -> int:
    return sum(q.stat().st_size for q in (p, Path(f"{p}-wal")) if q.exists())


def _child(path: Path, updates: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "core.evaluation.bench_session", str(path), str(updates)],
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"bench child failed on {path}: {out.stderr.strip()[-2000:]}")
    return json.loads(out.stdout)


def run(
    sizes: list[int],
    updates: int = 50,
    json_updates: int = 5,
    json_max: int = MAX_SESSION_ITEMS,
    backends: tuple[str, ...] = ("store", "json"),
    log=None,
) -> dict:
    """The bench's JSON (see the module doc); ``log(msg)`` hears each step."""
    from core.body.skeleton import default_character

    item = template_item(default_character())
    out: dict = {"sizes": {}, "baseline_json": {}}
    with tempfile.TemporaryDirectory(prefix="bench-session-") as tmp:
        for n in sizes:
            for backend in backends:
                key = "sizes" if backend == "store" else "baseline_json"
                if backend == "json" and n > json_max:
                    out[key][str(n)] = {
                        "skipped": f"a JSON session of more than {json_max:,} photos is not "
                        f"measured (it cannot be opened past {MAX_SESSION_ITEMS:,}; each save "
                        "rewrites the whole file)"
                    }
                    continue
                path = Path(tmp) / (f"s{n}.json" if backend == "json" else f"s{n}.ptsession")
                t = time.perf_counter()
                (write_json if backend == "json" else write_store)(path, item, n)
                build_s = time.perf_counter() - t
                k = updates if backend == "store" else max(3, json_updates * 1000 // max(n, 1000))
                res = _child(path, k)
                res["build_s"] = round(build_s, 2)
                out[key][str(n)] = res
                if log is not None:
                    log(f"{backend} {n}: {res}")
                path.unlink()
    lo, hi = str(min(sizes)), str(max(sizes))
    if "update_ms_median" in out["sizes"].get(lo, {}) and "update_ms_median" in out["sizes"].get(
        hi, {}
    ):
        out["update_ratio"] = {
            f"{hi}/{lo}": round(
                out["sizes"][hi]["update_ms_median"] / out["sizes"][lo]["update_ms_median"], 2
            )
        }
    out["conditions"] = {
        "cores": os.cpu_count(),
        "load_avg": [round(v, 2) for v in os.getloadavg()],
        "clicks_per_photo": len(item["constraints"]["constraints"]),
        "date": time.strftime("%Y-%m-%d"),
    }
    return out


if __name__ == "__main__":
    print(json.dumps(measure(sys.argv[1], int(sys.argv[2]))))
