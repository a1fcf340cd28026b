"""``posetrace bench batch``: photos per second of ``posetrace session solve`` with 1, 2,
... worker processes, and through a Dask cluster.

The session is generated: mannequins rendered in natural poses (sampled from the shipped
prior, standing on the floor) through a raised, turned camera, each photo clicked at the
14 joints people click (projected from the true pose, plus 1.5 px of noise), so every
photo is solved as a real one is. Few distinct renders are linked under many names
(hard links: each is its own file to the session). Each run is the real command in its
own process on a fresh copy of the session, so the rate is what a user waits for,
start-up (imports, the workers' prior and kernels) included: ``photos_per_s = photos /
wall seconds``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: render(ch, pose, azimuth, elevation) -> (RGB uint8 image, the camera it was seen by)
Render = Callable[..., tuple[np.ndarray, object]]


def make_session(
    folder: Path,
    render: Render,
    photos: int,
    distinct: int = 8,
    clicks: int = 14,
    seed: int = 0,
    name: str = "batch.ptsession",
    noise_px: float = 1.5,
) -> Path:
    """A session of ``photos`` photos (``distinct`` renders, linked) clicked at
    ``clicks`` joints; returns its file. Made through the session API, as a user would."""
    import cv2

    from core.annotate.session import Session
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.prior import load_prior
    from core.prior.sample import sample_poses
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.solve.constraints import Point2D

    ch = default_character()
    rng = np.random.default_rng(seed)
    X = sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, distinct, random_state=seed).X
    pics = folder / "renders"
    pics.mkdir(parents=True, exist_ok=True)
    names = list(PHOTO_JOINTS)[:clicks]
    points = K.compile_points(ch, names)
    truth = []
    for k, x in enumerate(X):
        rgb, cam = render(ch, x, azimuth=float(rng.uniform(-60, 60)), elevation=10.0)
        f = pics / f"render{k:02d}.jpg"
        cv2.imwrite(str(f), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        truth.append(cam.project(K.point_positions(ch, x, points)))
    photos_dir = folder / "photos"
    photos_dir.mkdir(exist_ok=True)
    files = []
    for i in range(photos):
        f = photos_dir / f"p{i:06d}.jpg"
        if not f.exists():
            os.link(pics / f"render{i % distinct:02d}.jpg", f)
        files.append(f)
    s = Session.new(ch)
    s.add_images(files)
    for i in range(photos):
        cset = s.constraint_set(i)
        y = truth[i % distinct] + rng.normal(0.0, noise_px, truth[i % distinct].shape)
        cset.extend(
            [
                Point2D(point=n, target=(float(v[0]), float(v[1])), camera="photo")
                for n, v in zip(names, y, strict=True)
            ]
        )
        s.update_item(i, constraints=cset)
    return s.save(folder / name)


def posetrace_command() -> list[str]:
    """The ``posetrace`` a user runs (this interpreter's console script)."""
    script = Path(sys.executable).with_name("posetrace")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "core.cli.main"]


def timed_solve(
    session: Path, extra: list[str], max_seconds: float, code: str | None = None
) -> dict:
    """Run ``posetrace session solve`` on ``session`` (with the posetrace source tree
    ``code`` when given: an older version as the baseline); wall seconds, summary."""
    cmd = [*posetrace_command(), "session", "solve", str(session)]
    cmd += ["--max-seconds", str(max_seconds)]
    env = dict(os.environ) | ({"PYTHONPATH": code} if code else {})
    t = time.perf_counter()
    out = subprocess.run([*cmd, *extra], capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd + extra)} failed: {out.stderr.strip()[-2000:]}")
    return {"wall_s": round(wall, 2), "summary": out.stdout.strip().splitlines()[-1]}


def run(
    render: Render,
    workers: list[int],
    photos: int = 120,
    cluster: bool = True,
    max_seconds: float = 10.0,
    baseline: str | None = None,
    log=None,
    repeats: int = 1,
) -> dict:
    """The bench's JSON (see the module doc). ``baseline``: a posetrace source tree whose
    one-process ``session solve`` (on the session saved as JSON, the format it reads) is
    timed in the same run as ``baseline_photos_per_s``. ``repeats``: rounds of every
    run, interleaved (1 worker, 2, ..., the cluster, then again), so that a machine
    whose speed drifts over minutes weighs on all alike: the rates are the rounds'
    medians, each speedup the median of the rounds' own ratios."""
    out: dict = {"photos": photos, "photos_per_s": {}, "wall_s": {}, "speedup": {}}
    rounds: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        folder = Path(tmp)
        t = time.perf_counter()
        master = make_session(folder, render, photos)
        out["make_s"] = round(time.perf_counter() - t, 1)

        def one(tag: str, extra: list[str]) -> float:
            s = folder / f"run-{tag}{master.suffix}"
            shutil.copyfile(master, s)
            r = timed_solve(s, extra, max_seconds)
            if log is not None:
                log(f"{tag}: {r}")
            s.unlink()
            return photos / r["wall_s"], r["wall_s"]

        known = _options()
        json_copy = None
        if baseline:
            from core.annotate.session import Session

            json_copy = folder / "baseline.json"
            old = Session.load(master)
            old.save(json_copy)
            old.close()
        for _ in range(max(1, repeats)):
            rnd: dict = {"rate": {}, "wall": {}}
            for n in workers:
                if "--workers" not in known:  # a posetrace before parallel workers
                    if n != 1:
                        rnd["rate"][str(n)] = None
                        continue
                    rate, wall = one("w1", [])
                else:
                    rate, wall = one(f"w{n}", ["--workers", str(n)])
                rnd["rate"][str(n)], rnd["wall"][str(n)] = rate, wall
            if json_copy is not None:
                r = timed_solve(json_copy, [], max_seconds, code=baseline)
                if log is not None:
                    log(f"baseline: {r}")
                rnd["baseline"] = photos / r["wall_s"]
            if cluster and "--cluster" in known:
                rnd["cluster"] = _cluster_runs(one, [n for n in workers if n > 1])
            rounds.append(rnd)
    med = lambda v: round(float(np.median(v)), 3)  # noqa: E731
    for n in workers:
        rates = [r["rate"][str(n)] for r in rounds]
        out["photos_per_s"][str(n)] = None if None in rates else med(rates)
        if None not in rates:
            out["wall_s"][str(n)] = med([r["wall"][str(n)] for r in rounds])
        if n != 1 and None not in rates and "1" in rounds[0]["rate"]:
            out["speedup"][str(n)] = round(
                med([r["rate"][str(n)] / r["rate"]["1"] for r in rounds]), 2
            )
    if json_copy is not None:
        out["baseline_photos_per_s"] = med([r["baseline"] for r in rounds])
    if rounds and "cluster" in rounds[0]:
        out["cluster_photos_per_s"], out["cluster_speedup"] = {}, {}
        for k in rounds[0]["cluster"]:
            out["cluster_photos_per_s"][k] = med([r["cluster"][k] for r in rounds])
            if "1" in rounds[0]["rate"]:
                ratios = [r["cluster"][k] / r["rate"]["1"] for r in rounds]
                out["cluster_speedup"][k] = round(med(ratios), 2)
    out["repeats"] = max(1, repeats)
    out["conditions"] = {
        "cores": os.cpu_count(),
        "load_avg": [round(v, 2) for v in os.getloadavg()],
        "max_seconds": max_seconds,
        "date": time.strftime("%Y-%m-%d"),
    }
    return out


def _options() -> str:
    """The help of ``posetrace session solve`` (which options this posetrace has)."""
    cmd = [*posetrace_command(), "session", "solve", "--help"]
    return subprocess.run(cmd, capture_output=True, text=True, check=False).stdout


def _cluster_runs(one, sizes: list[int]) -> dict[str, float]:
    """The same solve on a local Dask cluster of ``n`` single-threaded worker processes
    (loopback only), started here as a user's cluster would be already running:
    photos per second for each ``n``."""
    from distributed import LocalCluster

    res: dict[str, float] = {}
    for n in sizes:
        with LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None,
        ) as lc:  # fmt: skip
            rate, _ = one(f"c{n}", ["--cluster", lc.scheduler_address])
        res[str(n)] = rate
    return res


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps({"command": posetrace_command()}))
