"""Model and pose-database files (.npz): headers checked before reading, arrays read lazily.

The bad-inputs cases (a cut header, a declared 1e6 x 1e6 shape, a 400-digit shape, an
.npy given as an .npz), a 3.2 MB file holding 3.2 GB of zeros, and fuzzed files: only
:class:`ModelFormatError` / :class:`DatasetError` or a usable model come out.
"""

from __future__ import annotations

import io
import os
import random
import time
import tracemalloc
import zipfile

import bombs
import numpy as np
import pytest
from fuzzing import fuzz_settings
from hypothesis import given
from hypothesis import strategies as st

from core import limits
from core.data.dataset import PoseDatabase
from core.errors import DatasetError, ModelFormatError
from core.prior import load_prior
from core.prior.mfa import MFA
from core.util.npzio import NpzReader

RNG = np.random.default_rng(0)
Q = RNG.normal(size=(200, 6))


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("m") / "m.npz"
    MFA(2, 2, max_iter=3, random_state=0).fit(Q).save(p)
    return p


def _arrays(path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _npz(path, arrays: dict, compressed=False):
    with open(path, "wb") as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)
    return path


def _with_member(path, out, name: str, edit):
    """Copy of an .npz (stored members) with one member's bytes edited."""
    with zipfile.ZipFile(path) as z, zipfile.ZipFile(out, "w") as w:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == f"{name}.npy":
                data = edit(data)
            w.writestr(info.filename, data)
    return out


def _header(shape) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


def test_bad_headers_are_refused_before_reading(model_path, tmp_path):
    arrays = _arrays(model_path)
    name = "means"
    good = _header(arrays[name].shape)
    data = lambda raw: raw[len(good) :]  # noqa: E731
    cases = [  # a header that declares another shape, and damaged header text
        (lambda raw: _header((10**6, 10**6)) + data(raw), r"declares shape \(1000000, 1000000\) "
         r"\(8,000,000,000,000 bytes\) but holds 96 bytes"),
        (lambda raw: _header((10**400, 2)) + data(raw), r"declares shape \(1000.* \(about 10\^40\d bytes\) but holds 96 bytes"),
        (lambda raw: _header((-3, 2)) + data(raw), r"has a bad shape|unreadable header"),
        (lambda raw: raw[: len(good) // 2], r"has an unreadable header \(ValueError|TokenError"),
        (lambda raw: raw.replace(b"}", b"", 1), r"has an unreadable header"),
    ]  # fmt: skip
    for edit, message in cases:
        bad = _with_member(model_path, tmp_path / "bad.npz", name, edit)
        with pytest.raises(ModelFormatError, match=rf"bad.npz: array '{name}' ({message})"):
            load_prior(bad)


def test_object_arrays_npy_files_fifos_and_cut_files(model_path, tmp_path):
    arrays = _arrays(model_path)
    arrays["info"] = np.array([{"a": 1}], dtype=object)
    with open(tmp_path / "obj.npz", "wb") as fh:
        np.savez(fh, **arrays)  # allow_pickle is not a savez option: objects are pickled
    with pytest.raises(ModelFormatError, match="array 'info' holds Python objects"):
        load_prior(tmp_path / "obj.npz")
    np.save(tmp_path / "one.npy", Q)
    os.replace(tmp_path / "one.npy", tmp_path / "one.npz")
    with pytest.raises(DatasetError, match="one.npz: a single .npy array, not a pose database"):
        PoseDatabase.load(tmp_path / "one.npz")
    os.mkfifo(tmp_path / "fifo.npz")
    with pytest.raises(ModelFormatError, match="not a regular file"):
        load_prior(tmp_path / "fifo.npz")
    with pytest.raises(DatasetError, match="not a regular file"):
        PoseDatabase.load(tmp_path / "fifo.npz")
    raw = model_path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelFormatError, match="cut.npz"):
        load_prior(tmp_path / "cut.npz")


def test_an_array_that_is_not_needed_is_never_read(model_path, tmp_path):
    """A 1.5 GB zero array next to a model's arrays: the model loads in bounded memory."""
    p = bombs.npz_with_zeros(tmp_path / "m.npz", 1.5, "junk", extra=_arrays(model_path))
    assert p.stat().st_size < 4 * 2**20
    tracemalloc.start()
    t0 = time.perf_counter()
    m = load_prior(p)
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.isfinite(m.score(Q))
    assert peak < 50 * 2**20, peak  # was: every array read up front
    assert seconds < 10.0  # a hang guard, not a benchmark


@pytest.mark.parametrize("gigabytes, message", [(3.2, "more than the"), (1.5, r"compressed \d+:1")])
def test_a_zero_bomb_pose_database_is_refused(tmp_path, gigabytes, message):
    """3.2 MB holding 3.2 GB of zeros (past the array limit), and 1.5 GB (under it, but
    compressed far beyond what real data compresses)."""
    db = PoseDatabase(
        np.zeros((4, 3)), np.zeros((4, 6)), np.zeros(4, int), np.arange(4), np.array(["c"]),
        np.array(["01"]), np.array(["bvh"]), np.array([30.0]), 30.0, np.array(["a", "b", "c"]), {},
    )  # fmt: skip
    good = tmp_path / "good.npz"
    db.save(good)
    extra = {k: v for k, v in _arrays(good).items() if k != "poses"}
    p = bombs.npz_with_zeros(tmp_path / "bomb.npz", gigabytes, "poses", extra=extra)
    assert p.stat().st_size < 6 * 2**20
    t0 = time.perf_counter()
    with pytest.raises(DatasetError, match=rf"bomb.npz: array 'poses' is .*{message}"):
        PoseDatabase.load(p)
    assert time.perf_counter() - t0 < 10.0
    assert len(PoseDatabase.load(good)) == 4


def test_limits_are_the_documented_ones():
    assert limits.MAX_ARRAY_BYTES == 2 * 2**30 and limits.MAX_COMPRESSION_RATIO == 500


# --- fuzz ------------------------------------------------------------------------------


@st.composite
def mutated_npz(draw, arrays: dict) -> bytes:
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    arrays = dict(arrays)
    op = rnd.choice(["bytes", "bytes", "header", "array", "drop"])
    if op == "array":  # an array of another shape, dtype or value
        k = rnd.choice(sorted(arrays))
        a = arrays[k]
        numeric = a.dtype.kind in "fiu"
        arrays[k] = rnd.choice(
            [np.zeros((0,)), np.array("x"), a.T.copy(), np.ones((2, 2, 2)), np.array(10**18),
             np.full(a.shape, np.nan) if numeric else np.array([], a.dtype),
             a.astype(np.float32) if numeric else a.astype("S")]
        )  # fmt: skip
    elif op == "drop":
        del arrays[rnd.choice(sorted(arrays))]
    buf = io.BytesIO()
    if op == "header" or rnd.random() < 0.7:
        np.savez(buf, **arrays)
    else:
        np.savez_compressed(buf, **arrays)
    raw = bytearray(buf.getvalue())
    if op == "header":  # edit a header's text
        starts = [i for i in range(len(raw) - 6) if raw[i : i + 6] == b"\x93NUMPY"]
        i = rnd.choice(starts) + 10 + rnd.randrange(60)
        raw[i : i + 1] = rnd.choice([b"9" * 30, b"(", b")", b"'", b"-", b",", b"O", b"1e9", b""])
    elif op == "bytes":
        for _ in range(rnd.randint(1, 4)):
            i = rnd.randrange(len(raw))
            raw[i] = rnd.randrange(256)
    return bytes(raw)


@fuzz_settings(60)
@given(data=st.data())
def test_fuzz_model_npz(tmp_path_factory, model_path, data):
    raw = data.draw(mutated_npz(_arrays(model_path)))
    p = tmp_path_factory.mktemp("npz") / "m.npz"
    p.write_bytes(raw)
    try:
        m = load_prior(p)
    except ModelFormatError as exc:
        assert str(exc).startswith(str(p))
        return
    assert np.all(np.isfinite(m.score_samples(Q[:5])))


@fuzz_settings(40)
@given(data=st.data())
def test_fuzz_pose_database_npz(tmp_path_factory, data):
    db = PoseDatabase(
        RNG.normal(size=(6, 3)), RNG.normal(size=(6, 6)), np.array([0, 0, 0, 1, 1, 1]),
        np.arange(6), np.array(["a", "b"]), np.array(["01", "02"]), np.array(["bvh", "amc"]),
        np.array([30.0, 120.0]), 30.0, np.array(["x", "y", "z"]), {"source": "s"},
    )  # fmt: skip
    good = tmp_path_factory.mktemp("db") / "good.npz"
    db.save(good)
    raw = data.draw(mutated_npz(_arrays(good)))
    p = good.with_name("db.npz")
    p.write_bytes(raw)
    try:
        back = PoseDatabase.load(p)
    except DatasetError as exc:
        assert str(exc).startswith(str(p))
        return
    assert np.all(np.isfinite(back.poses)) and back.poses.shape[0] == len(back.clip)


def test_the_reader_is_lazy_and_checks_each_header_once(model_path):
    r = NpzReader(model_path, ModelFormatError)
    assert set(r) == set(_arrays(model_path)) and not r._cache
    name = next(iter(r))
    a = r[name]
    assert r[name] is a and list(r._cache) == [name]
    assert r.header(name).shape == a.shape
