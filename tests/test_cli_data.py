"""``posetrace data stats|build`` and ``posetrace convert``, called in-process.

Bad input exits with status 2 and one line naming the file, never a traceback; a
failed conversion leaves an existing output file as it was.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import synth

import core.util.fileio as fileio
from core.cli.main import main
from core.data.dataset import PoseDatabase


@pytest.fixture
def folder(ch, tmp_path):
    rng = np.random.default_rng(31)
    d = tmp_path / "mocap" / "77"
    d.mkdir(parents=True)
    (d / "77.asf").write_text(synth.character_asf(ch))
    (d / "77_01.amc").write_text(synth.character_amc(ch, synth.random_poses(ch, rng, 40)))
    (d / "77_02.amc").write_text(synth.character_amc(ch, synth.random_poses(ch, rng, 12)))
    (d / "77_03.amc").write_text("1\nroot 1 2 3\n")  # broken: reported, skipped
    return tmp_path / "mocap"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *names):
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().split("\n")
    assert len(lines) == 1, err
    assert lines[0].startswith("posetrace: error: ")
    for n in names:
        assert str(n) in lines[0], lines[0]


def test_data_stats_json(capsys, folder):
    code, out, _ = run(capsys, "data", "stats", folder, "--json")
    assert code == 0
    s = json.loads(out)
    assert {"clips", "frames", "subjects", "seconds", "by_format"} <= set(s)
    assert s["clips"] == 3 and s["frames"] == 40 + 12 + 1 and s["subjects"] == 1
    assert s["by_format"]["amc"]["clips"] == 3


def test_data_stats_text(capsys, folder):
    code, out, _ = run(capsys, "data", "stats", folder)
    assert code == 0 and out.startswith("3 clips, 53 frames, 1 subjects")


def test_data_build_json(capsys, folder, tmp_path, ch):
    out_npz = tmp_path / "out.npz"
    code, out, err = run(capsys, "data", "build", folder, "-o", out_npz, "--fps", "30", "--json")
    assert code == 0
    rep = json.loads(out)
    assert rep["clips_read"] == 2 and rep["clips_failed"] == 1
    assert rep["failures"][0]["clip"] == "77/77_03.amc"
    assert "77_03.amc" in err  # the skipped clip is logged on stderr
    assert rep["poses"] == 10 + 3 == rep["frames_kept"] and rep["fps"] == 30.0
    db = PoseDatabase.load(out_npz)
    assert len(db) == rep["poses"] and db.poses.shape[1] == ch.n_coords


def test_data_build_with_a_bad_character_file(capsys, folder, tmp_path):
    bad = tmp_path / "char.json"
    bad.write_text('{"format": "posetrace-character", "version": 9}')
    code, _, err = run(
        capsys, "data", "build", folder, "-o", tmp_path / "o.npz", "--character", bad
    )
    assert_one_line_error(code, err, bad, "version")
    assert not (tmp_path / "o.npz").exists()


def bvhio_frame_count(path) -> int:
    bvhio = pytest.importorskip("bvhio")
    root = bvhio.readAsHierarchy(str(path))
    return len(root.Keyframes)


def test_convert_amc_and_bvh(capsys, folder, tmp_path):
    out = tmp_path / "a.bvh"
    code, text, _ = run(capsys, "convert", folder / "77" / "77_01.amc", "-o", out)
    assert code == 0 and "40 frames" in text
    assert bvhio_frame_count(out) == 40
    out2 = tmp_path / "b.bvh"
    code, text, _ = run(capsys, "convert", out, "-o", out2, "--fps", "30", "--unit", "m")
    assert code == 0 and "10 frames" in text
    assert bvhio_frame_count(out2) == 10
    code, _, _ = run(capsys, "convert", folder / "77" / "77_02.amc", "-o", tmp_path / "c.bvh",
                     "--asf", folder / "77" / "77.asf")  # fmt: skip
    assert code == 0 and bvhio_frame_count(tmp_path / "c.bvh") == 12


def test_bad_inputs_exit_2_with_one_line(capsys, folder, tmp_path):
    txt = tmp_path / "notes.txt"
    txt.write_text("hi")
    cases = [
        (["convert", tmp_path / "missing.amc", "-o", tmp_path / "o.bvh"], ["missing.amc"]),
        (["convert", txt, "-o", tmp_path / "o.bvh"], ["notes.txt", ".amc or .bvh"]),
        (["convert", folder / "77" / "77_03.amc", "-o", tmp_path / "o.bvh"], ["77_03.amc", ":2:"]),
        (
            [
                "convert",
                folder / "77" / "77_01.amc",
                "-o",
                tmp_path / "o.bvh",
                "--asf",
                tmp_path / "no.asf",
            ],
            ["no.asf"],
        ),
        (
            ["convert", folder / "77" / "77_01.amc", "-o", tmp_path / "nodir" / "o.bvh"],
            ["nodir/o.bvh"],
        ),
        (["data", "stats", tmp_path / "nothing"], ["nothing"]),
        (["data", "build", tmp_path / "nothing", "-o", tmp_path / "o.npz"], ["nothing"]),
        (["data", "build", txt.parent / "empty", "-o", tmp_path / "o.npz"], ["empty"]),
        (["data", "build", folder, "-o", tmp_path / "nodir" / "o.npz"], ["nodir/o.npz"]),
    ]
    (tmp_path / "empty").mkdir()
    for argv, names in cases:
        code, _, err = run(capsys, *argv)
        if argv[0] == "data" and argv[1] == "build":
            err = "\n".join(ln for ln in err.split("\n") if not ln.startswith("skipped "))
        assert_one_line_error(code, err, *names)
    assert not (tmp_path / "o.bvh").exists() and not (tmp_path / "o.npz").exists()


def test_failed_conversion_keeps_the_existing_output(capsys, folder, tmp_path, monkeypatch):
    out = tmp_path / "keep.bvh"
    out.write_text("the user's old export")
    code, _, err = run(capsys, "convert", folder / "77" / "77_03.amc", "-o", out)
    assert_one_line_error(code, err, "77_03.amc")
    assert out.read_text() == "the user's old export"

    def no_space(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.os, "fsync", no_space)  # fails after half the file is written
    code, _, err = run(capsys, "convert", folder / "77" / "77_01.amc", "-o", out)
    assert_one_line_error(code, err, "No space left")
    assert out.read_text() == "the user's old export"
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []


def test_the_raw_data_is_found_one_way(tmp_path, monkeypatch):
    """core.resources.data_dir is where every part of posetrace looks for the raw data:
    $POSETRACE_DATA, else ../shared/data next to the repository; the ASF skeletons come
    from the pose database's recorded source first (relative to the working directory
    or to the repository, where ``posetrace data build`` recorded it from)."""
    from pathlib import Path

    from core.data.subjects import default_asf_source
    from core.resources import data_dir

    repo = Path(__file__).resolve().parents[1]
    monkeypatch.delenv("POSETRACE_DATA", raising=False)
    assert data_dir() == repo.parent / "shared" / "data"
    assert data_dir("photos") == repo.parent / "shared" / "data" / "photos"
    monkeypatch.setenv("POSETRACE_DATA", str(tmp_path))
    assert data_dir("cmu") == tmp_path / "cmu"
    assert default_asf_source({}) is None  # nothing there yet
    (tmp_path / "cmu").mkdir()
    assert default_asf_source({}) == tmp_path / "cmu"
    assert default_asf_source({"source": str(tmp_path / "missing")}) == tmp_path / "cmu"
    # a recorded source relative to the repository is found from any working directory
    own = repo / "tests" / "data"
    assert own.is_dir()
    monkeypatch.chdir(tmp_path)
    assert default_asf_source({"source": "tests/data"}) == own
