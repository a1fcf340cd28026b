"""``session solve --cluster``: a small session through a Dask ``LocalCluster`` of
worker processes on this machine (loopback only), one worker killed mid-run."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys

import pytest
from test_session_store import ROOT, _revs, _session, _statuses, _wait

distributed = pytest.importorskip("distributed")


@pytest.fixture
def cluster():
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            worker_dashboard_address=None,
        ) as lc,
        distributed.Client(lc) as client,
    ):
        yield lc, client


@pytest.mark.slow
def test_a_session_through_a_local_cluster_with_a_worker_killed(ch, tmp_path, cluster):
    lc, client = cluster
    f = _session(ch, tmp_path, 16, clicks=6)
    env = dict(os.environ) | {"PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "core.cli.main", "session", "solve", str(f)]
    cmd += ["--cluster", lc.scheduler_address, "--max-seconds", "1", "--starts", "2"]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait(lambda: _statuses(f).count("posed") >= 2 or p.poll() is not None, 300, "results")
        # kill a worker that is working on a photo (its processing tasks are retried)
        busy = {w: len(ts) for w, ts in client.processing().items()}
        victim = max(busy, key=busy.get)
        assert busy[victim] > 0, busy
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)
        killed_at = _statuses(f).count("posed")
        out, err = p.communicate(timeout=600)
    finally:
        if p.poll() is None:
            p.kill()
    assert killed_at < 16, "the run ended before a worker was killed: make it longer"
    assert p.returncode == 0, err
    assert _statuses(f) == ["posed"] * 16
    assert _revs(f) == [1] * 16  # each photo stored once, none lost
    with sqlite3.connect(f) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_an_unreachable_scheduler_is_a_one_line_error(ch, tmp_path, capsys):
    from core.cli.main import main

    f = _session(ch, tmp_path, 1, clicks=6)
    code = main(
        ["session", "solve", str(f), "--cluster", "tcp://127.0.0.1:9", "--max-seconds", "1"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in err, err


def test_bench_batch_interleaves_its_rounds_and_reports_medians(capsys):
    """``posetrace bench batch``: every run in each of the rounds (1 worker, 2, the
    cluster), the rates their medians and each speedup the median of its rounds'
    ratios, in the JSON keys the issue names."""
    from core.cli.main import main

    argv = ["bench", "batch", "--workers", "1,2", "--photos", "6", "--repeats", "2"]
    assert main([*argv, "--max-seconds", "0.3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["repeats"] == 2 and d["photos"] == 6
    assert set(d["photos_per_s"]) == {"1", "2"} and all(v > 0 for v in d["photos_per_s"].values())
    assert set(d["speedup"]) == {"2"} and set(d["cluster_speedup"]) == {"2"}
    assert d["cluster_photos_per_s"]["2"] > 0
