"""The solver on degenerate input: every numerical failure (OpenCV's PnP refusing,
singular normal equations, non-finite energies) ends in the best finite pose found,
with a warning in the result, or in a ConstraintError naming the constraints; the
time cap holds for the whole search; energies in ``--json`` are always finite."""

from __future__ import annotations

import json
import math
import types

import numpy as np
import pytest

import core.solve.run as run_module
import core.solve.terms as terms_module
from core.cli.main import main
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.solve.constraints import ConstraintSet, Point2D, Point3D
from core.solve.energy import PriorEnergy
from core.solve.options import SolveOptions
from core.solve.solver import Solver

FIVE = ("head", "neck", "pelvis", "left_wrist", "right_wrist")


def camera(fx: float = 1600.0) -> PinholeCamera:
    return PinholeCamera(1280, 960, fx, R=np.diag([1.0, -1.0, -1.0]), t=np.array([0, 0.9, 3.75]))


def clicks(ch, targets, fx: float = 1600.0, sigma: float | None = None) -> ConstraintSet:
    cs = ConstraintSet(ch, cameras={"photo": camera(fx)})
    for name, t in zip(FIVE, targets, strict=False):
        cs.add(Point2D(point=name, target=tuple(t), camera="photo", sigma=sigma))
    return cs


def finite_result(r) -> bool:
    vals = [r.energy, *r.energies.values(), *r.x]
    return all(math.isfinite(v) for v in vals) and all(finite_result(h) for h in r.hypotheses)


def strict_json(text: str):
    """JSON as other tools read it: NaN and Infinity are not JSON."""

    def refuse(name):
        raise ValueError(f"{name} in JSON output")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("hypotheses", [1, 3])
def test_clicks_all_at_one_pixel_give_a_finite_pose_and_say_why(ch, prior, hypotheses):
    # OpenCV's SQPnP asserts a spread of the image points (cv2.error before the fix)
    r = Solver(ch, prior, SolveOptions(max_seconds=5)).solve(
        clicks(ch, [(640, 300)] * 5), hypotheses=hypotheses
    )
    assert finite_result(r)
    assert len(r.warnings) == 1 and "PnP could not place the body" in r.warnings[0]
    assert "camera 'photo'" in r.warnings[0]
    assert r.to_dict()["warnings"] == r.warnings


def test_collinear_clicks_solve_without_warnings(ch, prior):
    cs = clicks(ch, [(640, 100 + 50 * i) for i in range(5)])
    r = Solver(ch, prior).solve(cs, hypotheses=3)
    assert finite_result(r) and r.warnings == []
    assert "warnings" not in r.to_dict()


def test_singular_normal_equations_give_the_best_finite_pose(ch, prior):
    # a focal length of 1e15 px (legal in a file): the root's normal equations are
    # singular in double precision (LinAlgError "Singular matrix" before the fix)
    cs = ConstraintSet(ch, cameras={"photo": camera(1e15)})
    cs.add(Point2D(point="head", target=(640, 300), camera="photo", sigma=0.002))
    for hyp in (1, 3):
        r = Solver(ch, prior).solve(cs, hypotheses=hyp)
        assert finite_result(r)
        assert any("singular" in w for w in r.warnings), r.warnings
    # the same with five clicks a few pixels apart: PnP fails (their spread is 1e-12 of
    # the focal length), then the search goes on from the fallback start
    cs = clicks(ch, [(600 + i, 300 + 7 * i) for i in range(5)], fx=1e15, sigma=0.002)
    r = Solver(ch, prior).solve(cs)
    assert finite_result(r) and any("PnP" in w for w in r.warnings)


def test_scipy_backend_on_the_same_degenerate_clicks(ch, prior):
    r = Solver(ch, prior, SolveOptions(backend="scipy", max_iterations=30)).solve(
        clicks(ch, [(640, 300)] * 5)
    )
    assert finite_result(r) and any("PnP" in w for w in r.warnings)


def test_non_finite_energy_everywhere_is_a_constraint_error_naming_it(ch, prior, monkeypatch):
    cs = ConstraintSet(ch)
    cs.add(Point3D(point="head", target=(0, 1.7, 0), id="the-head"))
    cs.add(Point3D(point="left_wrist", target=(0.5, 1, 0), id="the-wrist"))
    # a term whose residual overflows (as a far-out-of-range number would)
    real = terms_module.Points3DTerm.evaluate

    def overflowing(self, P, J, jac):
        r, Jr = real(self, P, J, jac)
        r = r.copy()
        r[:3] = np.inf  # the first constraint's three rows
        return r, Jr

    monkeypatch.setattr(terms_module.Points3DTerm, "evaluate", overflowing)
    with pytest.raises(ConstraintError, match="no finite energy.*point3d the-head") as info:
        Solver(ch, prior).solve(cs)
    assert "the-wrist" not in str(info.value)
    with pytest.raises(ConstraintError, match="the-head"):
        Solver(ch, prior).solve(cs, x0=ch.neutral_pose())


def test_derivatives_failing_midway_keep_the_best_finite_pose(ch, prior, monkeypatch):
    cs = clicks(ch, [(640, 200), (640, 260), (640, 420), (560, 400), (720, 400)])
    calls = {"n": 0}
    real = PriorEnergy.grad_hess

    def failing(self, x):
        calls["n"] += 1
        if calls["n"] > 3:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real(self, x)

    monkeypatch.setattr(PriorEnergy, "grad_hess", failing)
    r = Solver(ch, prior).solve(cs)
    assert finite_result(r)
    assert any("derivatives failed (LinAlgError" in w for w in r.warnings), r.warnings


class FakeClock:
    """perf_counter advancing 1 ms per call: the cap logic, not the machine's speed."""

    def __init__(self):
        self.t = 0.0

    def perf_counter(self):
        self.t += 1e-3
        return self.t


@pytest.mark.parametrize("hypotheses", [1, 3])
def test_the_time_cap_holds_for_the_whole_search(ch, prior, monkeypatch, hypotheses):
    # before: each start's refine had its own cap and the depth-flip search three
    # times the cap (34 of 102 random solves past --max-seconds, worst 2.2x)
    clock = FakeClock()
    monkeypatch.setattr(run_module, "time", types.SimpleNamespace(perf_counter=clock.perf_counter))
    cs = clicks(ch, [(640, 200), (640, 260), (640, 420), (560, 400), (720, 400)])
    cap = 0.08  # 80 clock ticks: less than the search takes
    t0 = clock.t
    r = Solver(ch, prior, SolveOptions(max_seconds=cap)).solve(cs, hypotheses=hypotheses)
    # within the cap, give or take the few clock reads that time the result itself
    assert clock.t - t0 <= cap + 0.005
    assert r.time_limited and finite_result(r)


def test_cli_json_energies_finite_and_warnings_on_stderr(ch, tmp_path, capsys):
    f = tmp_path / "same_pixel.json"
    clicks(ch, [(640, 300)] * 5).save(f)
    out = tmp_path / "r.json"
    assert main(["solve", str(f), "--json", str(out), "--max-seconds", "5"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert f"posetrace: warning: {f}: camera 'photo': PnP could not place the body" in err
    d = strict_json(out.read_text())
    assert math.isfinite(d["energy"]) and all(math.isfinite(v) for v in d["energies"].values())
    assert all(math.isfinite(h["energy"]) for h in d.get("hypotheses", []))
    assert "PnP" in d["warnings"][0]


def test_cli_json_energies_finite_at_the_tightest_sigmas(ch, tmp_path, capsys):
    # the documented minimum sigma (1/1000 of the default) with targets far apart
    cs = ConstraintSet(ch, cameras={"photo": camera()})
    cs.add(Point2D(point="head", target=(0, 0), camera="photo", sigma=0.002))
    cs.add(Point2D(point="left_ankle", target=(1279, 959), camera="photo", sigma=0.002))
    cs.add(Point3D(point="right_wrist", target=(1e6, -1e6, 1e6), sigma=1e-5))
    f = tmp_path / "tight.json"
    cs.save(f)
    assert main(["solve", str(f), "--json", "-", "--max-seconds", "2"]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    d = strict_json(captured.out)
    assert math.isfinite(d["energy"]) and all(math.isfinite(v) for v in d["energies"].values())


def test_bench_solve_cap_runs(capsys):
    assert main(["bench", "solve-cap", "--n", "2", "--max-seconds", "0.2", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n"] == 2 and d["other_exceptions"] == {} and d["nonfinite_energies"] == 0
    assert {"share_past_cap", "worst_ratio", "median_ratio"} <= set(d)


def test_compiled_2d_points_match_the_numpy_path(monkeypatch):
    # core.solve._kernels.points2d against PinholeCamera.project_with_jacobian and the
    # chain rule in numpy, with a point behind the camera (clamped depth)
    cam = camera()
    rng = np.random.default_rng(0)
    P = rng.normal(size=(6, 3)) * 0.5
    P[5] = [0.0, 0.9, 4.5]  # behind the camera (its centre is at z = 3.75, looking at -z)
    J = rng.normal(size=(6, 3, 50))
    term = terms_module.Points2DTerm(
        list("abcd"), cam, [0, 2, 3, 5], rng.normal(size=(4, 2)) * 100 + 600, [0.5, 1, 2, 0.25]
    )
    r, Jr = term.evaluate(P, J, True)
    r0, _ = term.evaluate(P, J, False)
    monkeypatch.setattr(terms_module, "PinholeCamera", type("Other", (), {}))
    r_np, J_np = term.evaluate(P, J, True)
    assert np.allclose(r, r_np, rtol=1e-12, atol=1e-9) and np.allclose(r0, r_np, atol=1e-9)
    assert np.allclose(Jr, J_np, rtol=1e-12, atol=1e-6)
