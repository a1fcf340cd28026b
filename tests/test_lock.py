"""The lock is what gets installed: every dependency pyproject.toml names (the test
extras included) is pinned in requirements.lock at a version its range allows, and the
README's two commands and .ci/run install through it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

TOP = Path(__file__).resolve().parents[1]


def _lock() -> dict[str, str]:
    pins = {}
    for i, line in enumerate((TOP / "requirements.lock").read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([^\s;]+)", line)
        assert m, f"requirements.lock:{i}: not 'name==version': {line!r}"
        pins[canonicalize_name(m[1])] = m[2]
    return pins


def test_every_dependency_is_pinned_within_its_range():
    project = tomllib.loads((TOP / "pyproject.toml").read_text())["project"]
    wanted = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        wanted += extra
    pins = _lock()
    for spec in wanted:
        req = Requirement(spec)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is a dependency but not in requirements.lock"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"requirements.lock pins {req.name}=={pins[name]}, outside {req.specifier}"
        )


def test_the_setup_commands_install_through_the_lock():
    readme = (TOP / "README.md").read_text()
    setup = readme.split("## Set up", 1)[1].split("\n## ", 1)[0]
    cmds = re.findall(r"```\n(.*?)\n```", setup, flags=re.S)
    ci = (TOP / ".ci" / "run").read_text()
    for cmd in cmds + [ci]:
        assert "pip install" in cmd and "-c requirements.lock" in cmd, cmd
