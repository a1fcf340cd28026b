"""The README is what a newcomer needs and its commands are CI's; the constraint-set
example of docs/files.md (the README points there) loads and solves."""

from __future__ import annotations

import json
import re
from pathlib import Path

from core.body.skeleton import default_character
from core.solve.constraints import ConstraintSet

README = Path(__file__).resolve().parents[1] / "README.md"
FILES_DOC = README.parent / "docs" / "files.md"


def test_the_constraint_set_example_loads_and_solves():
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.solve.solver import Solver

    blocks = re.findall(r"```json\n(.*?)```", FILES_DOC.read_text(), flags=re.S)
    assert blocks, "docs/files.md has no JSON example"
    ch = default_character()
    cs = ConstraintSet.from_dict(json.loads(blocks[0]), ch, "docs/files.md")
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
    from core.body import kinematics as K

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


def test_repository_holds_no_machine_paths_or_work_reports():
    """The repository is the product: no absolute paths of a developer's machine, no
    working agreements or closing notes; product documentation lives in docs/."""
    import subprocess

    top = README.parent
    try:
        files = subprocess.run(
            ["git", "ls-files"], cwd=top, capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        files = [str(p.relative_to(top)) for p in top.rglob("*") if p.is_file()]
    assert not [f for f in files if f.startswith("notes/")], "work notes belong in the issue"
    bad = []
    pattern = re.compile(r"(?<![\w.])/(?:work|root|home/\w+)/")
    for f in files:
        p = top / f
        if p.suffix not in {".py", ".md", ".json", ".toml", ".txt", ".cfg", ".sh", ""}:
            continue
        if not p.is_file() or p.stat().st_size > 2_000_000:
            continue
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if pattern.search(line) and "test_repository_holds_no_machine_paths" not in line:
                bad.append(f"{f}:{n}: {line.strip()[:80]}")
    assert not bad, "machine paths in the repository:\n" + "\n".join(bad)
    readme = README.read_text()
    for link in re.findall(r"\]\((docs/[^)]+)\)|`(docs/[^`\s]+)`", readme):
        target = next(x for x in link if x)
        assert (top / target).exists(), f"README links a missing file: {target}"


def test_the_readme_is_a_short_guide():
    """A user's guide: at most 250 lines, with the walk-through; measurements live in
    docs/ (each with its command and date), not in the README."""
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    assert "## Five minutes with posetrace" in text
    assert "```json" not in text, "the constraint-set example lives in docs/files.md"


def _doc_names(path: Path) -> list[tuple[int, str, str]]:
    """(line, kind, name) for every module path, dotted core/app name and ``python -m``
    module a document names."""
    out = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        for m in re.finditer(r"(?<![\w/.])((?:core|app|docs|tests|resources)/[\w/.\-]+\.py)", line):
            out.append((n, "path", m.group(1)))
        for m in re.finditer(r"`((?:core|app)(?:\.\w+)+)", line):
            out.append((n, "name", m.group(1)))
        for m in re.finditer(r"python -m ((?:core|app|docs)(?:\.\w+)+)", line):
            out.append((n, "module", m.group(1)))
    return out


def _resolves(name: str) -> bool:
    import importlib

    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def test_the_docs_name_only_files_and_modules_that_exist():
    """Every source path, ``core.x.y`` name and ``python -m`` command in the README and
    docs/ exists, run from the top of the repository (the layout change moved many)."""
    import importlib.util

    top = README.parent
    bad = []
    for doc in [README, *sorted((top / "docs").glob("*.md"))]:
        for n, kind, name in _doc_names(doc):
            where = f"{doc.relative_to(top)}:{n}: {name}"
            if kind == "path" and not (top / name).exists():
                bad.append(where)
            elif kind == "name" and not _resolves(name):
                bad.append(where)
            elif kind == "module" and importlib.util.find_spec(name) is None:
                bad.append(where)
        for link in re.findall(r"\]\(([^)#:]+\.(?:md|png))", doc.read_text()):
            if not (doc.parent / link).exists():
                bad.append(f"{doc.relative_to(top)}: link {link}")
    assert not bad, "the docs name what does not exist:\n" + "\n".join(bad)
