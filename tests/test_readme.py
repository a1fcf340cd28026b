"""The README's examples are real: its constraint-set JSON loads and solves."""

from __future__ import annotations

import json
import re
from pathlib import Path

from core.constraints import ConstraintSet
from core.skeleton import default_character

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_constraint_example_loads_and_solves():
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.solver import Solver

    blocks = re.findall(r"```json\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no JSON example"
    ch = default_character()
    cs = ConstraintSet.from_dict(json.loads(blocks[0]), ch, "README.md")
    assert {c.kind for c in cs} == {
        "point2d",
        "point3d",
        "distance3d",
        "distance2d",
        "orientation2d",
        "fixed",
    }
    r = Solver(ch, load_prior(resource_path(DEFAULT_PRIOR))).solve(cs)
    assert abs(r.energy - sum(r.energies.values())) < 1e-6
    # the example was made from a natural standing pose: its solution stands on the
    # floor (y = 0) with the pelvis at hip height, not lying in the air
    from core import kinematics as K

    P = K.joint_positions(ch, r.x)
    assert abs(P[:, 1].min()) < 0.06
    assert 0.75 < P[ch.joint_index("root"), 1] < 1.0
    for c in cs:
        assert r.energies[c.kind] < 1.0, c.kind  # every constraint met within its sigma


def test_readme_has_exactly_the_two_setup_commands():
    text = README.read_text()
    setup = text.split("## Set up", 1)[1].split("\n## ", 1)[0]
    cmds = re.findall(r"```\n(.*?)\n```", setup, flags=re.S)
    assert len(cmds) == 2
    ci = (README.parent / ".ci" / "run").read_text()
    assert cmds[1].strip() in ci
