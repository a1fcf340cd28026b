"""docs.tools.foreign_table: the foreign-skeleton tables filled from the runs' JSON."""

from __future__ import annotations

import json

import pytest

from core.evaluation.evaluate import METHODS
from docs.tools import foreign_table as T


def _eval(scale: float, honest: bool = True) -> dict:
    t = {m: round(scale * (3.0 - 0.1 * i), 3) for i, m in enumerate(METHODS)}
    r = {
        "table1": {"full": t},
        "details": {
            "table1": {"full": {"MFA": {"median_cm": 2.2}, "IK": {"time_limited": 0.0}}},
            "photo_ideal": {"MFA": {"time_limited": 0.04}},
        },
        "photo_ideal": {m: v + 1 for m, v in t.items()},
        "nearest_training_pose_cm": {"mean": 6.0},
        "config": {"n_test": 200},
    }
    if honest:
        r.update(photo={m: v + 2 for m, v in t.items()}, photo_floor_cm=1.5)
        r["photo_hypotheses"] = {"first_cm": 4.1, "best_of_3_cm": 3.6}
        r["photo_config"] = {"n_test": 150}
    return r


@pytest.fixture
def runs(tmp_path):
    d = tmp_path / "runs"
    d.mkdir()
    rt = {"mean": 0.5, "median": 0.4, "p95": 1.9, "max": 5.0, "pose_mean_p95": 1.4}
    for name in ("mixamo-apose", "unreal-zup"):
        w = {"note": f"{name} note", "clips": 2, "frames": 50, "roundtrip_cm": rt}
        (d / f"{name}.write.json").write_text(json.dumps(w))
        i = {"scheme": name[:5], "up": "y", "unit": "cm", "ignored": ["a"], "unmapped": []}
        (d / f"{name}.inspect.json").write_text(json.dumps({**i, "rest": "frame 0 (T-pose)"}))
    (d / "mixamo-apose.eval.json").write_text(json.dumps(_eval(1.1)))
    (d / "unreal-zup.eval.json").write_text("")  # a run that did not finish: no row
    (d / "cmu.eval.json").write_text(json.dumps(_eval(1.0)))
    return d


def test_tables_have_a_row_per_run_and_fill_is_repeatable(runs, tmp_path):
    doc = tmp_path / "doc.md"
    marks = "".join(f"<!-- foreign:{n} -->\nold\n<!-- /foreign:{n} -->\n\n" for n in
                    ("sets", "table1", "photo", "summary"))  # fmt: skip
    doc.write_text("# doc\n\n" + marks + "end\n")
    assert T.main([str(runs), "--fill", str(doc)]) == 0
    once = doc.read_text()
    assert "old" not in once and once.startswith("# doc") and once.endswith("end\n")
    assert T.main([str(runs), "--fill", str(doc)]) == 0 and doc.read_text() == once
    d = T.load_runs(runs)
    sets = T.sets_table(d).splitlines()
    assert len(sets) == 4 and "`unreal-zup`" in sets[3] and "frame 0 (T-pose)" in sets[3]
    t1 = T.table1_table(d).splitlines()
    assert len(t1) == 4 and t1[2].startswith(f"| {T.CMU_ROW} | 200 | 6.0 | 3.0 |")
    assert all(len(x.split("|")) == len(t1[0].split("|")) for x in t1)
    # MFA / IK = 2.5 / 3.0, the best, MFA's median, no solve cut by the time cap
    assert t1[2].endswith("| 0.833 | MFA | 2.2 | none |")
    ph = T.photo_table(d).splitlines()
    assert [x.split(" | ")[1] for x in ph[2:]] == ["honest", "ideal", "honest", "ideal"]
    assert "| honest | 150 |" in ph[2] and ph[2].endswith("| 4.1 / 3.6 | 1.5 | none |")
    assert ph[3].endswith("| MFA |  |  | MFA 4% |")  # ideal: no hypotheses run, no floor
    assert all(len(x.split("|")) == len(ph[0].split("|")) for x in ph)
    assert T.summary(d).startswith("MFA / IK on the CMU held-out poses 0.83 (Table 1)")


def test_a_document_without_the_markers_is_refused(runs, tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("no markers\n")
    with pytest.raises(SystemExit, match="no <!-- foreign:NAME --> markers"):
        T.main([str(runs), "--fill", str(doc)])
    assert doc.read_text() == "no markers\n"
    doc.write_text("<!-- foreign:summary -->\n<!-- /foreign:summary -->\n")  # one is enough
    assert T.main([str(runs), "--fill", str(doc)]) == 0
    assert doc.read_text().splitlines()[1].startswith("MFA / IK on the CMU held-out poses")
