"""Fuzz tests of the readers the other fuzz files do not cover: joint mapping files
(``--map``), model sidecars (read back by ``train-grid``), and constraint sets through
the solver (any set a file may hold: only a ConstraintError, finite energies, JSON
that other tools read).

``POSETRACE_FUZZ_EXAMPLES=N`` explores N random examples per test (see fuzzing.py).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from fuzzing import fuzz_settings, mutated_json
from hypothesis import given
from hypothesis import strategies as st

from core.body.skeleton import default_character
from core.errors import ConstraintError, MocapFormatError, ModelFormatError
from core.evaluation.bench_solve_cap import random_constraint_set
from core.evaluation.train_grid import GridRow, grid_markdown
from core.mocap.bvh import parse_bvh
from core.resources import DEFAULT_PRIOR, resource_path
from core.retarget.figures import FIGURES, figure_bvh
from core.retarget.retarget import bvh_to_poses
from core.retarget.schemes import load_joint_map
from core.solve.options import SolveOptions
from core.solve.solver import Solver
from core.training.train import TrainConfig, read_sidecar, sidecar_path

CH = default_character()

MAP = {
    "format": "posetrace-joint-map",
    "version": 1,
    "scheme": "auto",
    "joints": {"left_forearm": "mixamorig:LeftForeArm", "spine": ["mixamorig:Spine"]},
    "ignore": ["mixamorig:LeftHandThumb1"],
    "up": "y",
    "straight_limbs": False,
}


@pytest.fixture(scope="module")
def mixamo_motion():
    X = np.tile(CH.neutral_pose(), (3, 1))
    X[:, 1] = 1.0
    X[1:, 6:] = CH.clip_to_limits(0.2 * np.random.default_rng(3).standard_normal((2, CH.n_coords)))
    return parse_bvh(figure_bvh(CH, X, FIGURES["mixamo-apose"]), "mixamo.bvh")


def _write(tmp_path_factory, text: str, name: str) -> Path:
    p = tmp_path_factory.mktemp("fuzz") / name
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    return p


def strict_json(text: str):
    def refuse(name):
        raise ValueError(f"{name} in JSON output")

    return json.loads(text, parse_constant=refuse)


def test_the_seed_map_retargets(mixamo_motion, tmp_path):
    p = tmp_path / "map.json"
    p.write_text(json.dumps(MAP))
    Y, _ = bvh_to_poses(mixamo_motion, CH, joint_map=load_joint_map(p))
    assert Y.shape == (3, CH.n_pose) and np.all(np.isfinite(Y))


@fuzz_settings(40)
@given(text=mutated_json(MAP))
def test_fuzz_joint_map(tmp_path_factory, mixamo_motion, text):
    p = _write(tmp_path_factory, text, "map.json")
    try:
        jm = load_joint_map(p)
    except MocapFormatError as exc:
        assert str(p) in str(exc)
        return
    # accepted: retargeting with it succeeds with finite poses or says why it cannot
    try:
        Y, _ = bvh_to_poses(mixamo_motion, CH, joint_map=jm)
    except MocapFormatError:
        return
    assert np.all(np.isfinite(Y))


SIDECAR = read_sidecar(sidecar_path(resource_path(DEFAULT_PRIOR)))
SIDECAR["recon"] = {
    "v2-n5-s0": {"n_test": 5, "seed": 0, "IK": 3.1, "MFA": 2.2, "MFA_median": 2.0,
                 "MFA_per_pose": [2.0, 2.1, 2.2, 2.3, 2.4], "IK_per_pose": [3, 3, 3, 3, 3.5]}
}  # fmt: skip


def test_sidecar_errors_name_the_file_and_field(tmp_path):
    p = tmp_path / "m.json"
    for edit, message in [
        (lambda d: d.update(iterations="12"), r"field 'iterations': expected int, got str"),
        (lambda d: d.update(converged=1), r"field 'converged': expected bool, got 1"),
        (lambda d: d.pop("heldout_loglik_per_pose"), r"'heldout_loglik_per_pose' is missing"),
        (lambda d: d.update(split=[1]), r"field 'split': expected dict, got list"),
        (lambda d: d["recon"]["v2-n5-s0"].update(MFA=None), r"'recon.v2-n5-s0.MFA': expected"),
        (lambda d: d["recon"]["v2-n5-s0"].update(MFA_per_pose=["x"]), r"_per_pose\[\]"),
        (lambda d: d.update(sidecar_version=2), r"field 'sidecar_version': unsupported 2"),
        (lambda d: d.pop("sidecar_version"), r"field 'sidecar_version' is missing"),
    ]:
        d = json.loads(json.dumps(SIDECAR))
        edit(d)
        p.write_text(json.dumps(d))
        with pytest.raises(ModelFormatError, match=message) as info:
            read_sidecar(p)
        assert str(info.value).startswith(str(p))
    p.write_text("[" * 5000)
    with pytest.raises(ModelFormatError, match="nested more than"):
        read_sidecar(p)


@fuzz_settings(60)
@given(text=mutated_json(SIDECAR))
def test_fuzz_model_sidecar(tmp_path_factory, text):
    p = _write(tmp_path_factory, text, "model.json")
    try:
        info = read_sidecar(p)
    except ModelFormatError as exc:
        assert str(exc).startswith(str(p))
        return
    # accepted: the grid's table of it renders (what a reused sidecar goes through)
    cfg = TrainConfig(n_components=int(info["n_components"]), n_factors=int(info["n_factors"]))
    recon = next(iter(info.get("recon", {}).values()), None)
    assert "|" in grid_markdown([GridRow(cfg, info, recon)])


@fuzz_settings(6)
@given(seed=st.integers(0, 2**32 - 1))
def test_fuzz_solver_constraint_sets(prior, seed):
    rng = np.random.default_rng(seed)
    cs, hypotheses = random_constraint_set(CH, prior, rng)
    try:
        r = Solver(CH, prior, SolveOptions(max_seconds=0.3)).solve(cs, hypotheses=hypotheses)
    except ConstraintError:
        return
    d = strict_json(json.dumps(r.to_dict(CH)))
    assert math.isfinite(d["energy"]) and all(math.isfinite(v) for v in d["energies"].values())
    assert np.all(np.isfinite(r.x))
