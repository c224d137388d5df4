"""A Dataset built from numeric arrays keeps them as columns (no pandas until a DataFrame is needed): the same
values, errors and files as the DataFrame-backed dataset of the same table."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mfid.errors import DatasetError
from mfid.io import Dataset, read_dataset

ROOT = Path(__file__).resolve().parents[1]
N = 400


def _arrays(seed=0):
    rng = np.random.default_rng(seed)
    return dict(t=np.arange(N) * 1e-3, q=rng.normal(size=(N, 2)), qd=rng.normal(size=(N, 2)),
                qdd=rng.normal(size=(N, 2)), tau=rng.normal(size=(N, 2)), x=rng.normal(size=(N, 2)),
                x_des=rng.normal(size=(N, 2)),
                extra={"true_q": rng.normal(size=(N, 2)), "true_J_err": rng.random(N), "count": np.arange(N),
                       "flag": rng.random(N) > 0.5},
                meta={"dt": 1e-3, "robot": "planar2"})


def _frame_backed(ds: Dataset) -> Dataset:
    """The same table as a DataFrame-backed Dataset (the path every dataset took before)."""
    return Dataset(pd.DataFrame({c: ds.frame[c].to_numpy() for c in ds.columns}), ds.meta, source="Dataset.from_arrays")


def test_numeric_arrays_stay_columns_and_match_the_frame_path():
    ds = Dataset.from_arrays(**_arrays())
    assert ds._arrays is not None and ds._table is None  # no DataFrame built yet
    ref = _frame_backed(ds)
    assert ref._arrays is None
    assert (ds.N, ds.n, ds.m, ds.columns) == (ref.N, ref.n, ref.m, ref.columns)
    for block in ("t", "q", "qd", "qdd", "tau", "x", "x_des", "q_des"):
        a, b = getattr(ds, block), getattr(ref, block)
        assert (a is None) == (b is None)
        if a is not None:
            assert a.dtype == np.float64 and np.array_equal(a, b)
    assert np.array_equal(ds.true("q"), ref.true("q")) and np.array_equal(ds.true("J_err"), ref.true("J_err"))
    assert ds.segments() == ref.segments() == [(0, N)]
    assert ds.has("flag") and ds.has("x") and not ds.has("q_des") and not ds.has("nope")
    pd.testing.assert_frame_equal(ds.frame, ref.frame)
    assert list(ds.frame.dtypes.astype(str)[["count", "flag"]]) == ["int64", "bool"]
    q = ds.q
    q[:] = 0.0  # a copy: the dataset is unchanged
    assert np.array_equal(ds.q, ref.q)


@pytest.mark.parametrize("suffix", [".parquet", ".csv", ".csv.gz"])
def test_the_files_are_those_of_the_frame_path(tmp_path, suffix):
    ds = Dataset.from_arrays(**_arrays(1))
    a, b = ds.write(tmp_path / f"a{suffix}"), _frame_backed(ds).write(tmp_path / f"b{suffix}")
    if suffix == ".csv.gz":  # gzip stores the file name: compare the text
        import gzip

        assert gzip.decompress(a.read_bytes()) == gzip.decompress(b.read_bytes())
    else:
        assert a.read_bytes() == b.read_bytes()
    pd.testing.assert_frame_equal(read_dataset(a).frame, ds.frame)


@pytest.mark.parametrize("bad, match", [
    (lambda kw: kw["q"].__setitem__((5, 1), np.nan), "column q_2 has NaN .* at row 5"),
    (lambda kw: kw["tau"].__setitem__((7, 0), np.inf), "column tau_1 has inf at row 7"),
    (lambda kw: kw["qd"].__setitem__((3, 0), 1e13), "column qd_1 has 1e\\+13, beyond"),
    (lambda kw: kw["t"].__setitem__(9, kw["t"][8]), "column t is not strictly monotonic at row 9"),
])
def test_bad_values_raise_as_on_the_frame_path(bad, match):
    kw = _arrays(2)
    bad(kw)
    with pytest.raises(DatasetError, match=match) as got:
        Dataset.from_arrays(**kw)
    columns = {"t": kw["t"]}
    for name in ("q", "qd", "qdd", "tau", "x", "x_des"):
        columns.update({f"{name}_{j + 1}": kw[name][:, j] for j in range(2)})
    with pytest.raises(DatasetError) as ref:
        Dataset(pd.DataFrame(columns), source="Dataset.from_arrays")
    assert str(got.value) == str(ref.value)


def test_text_or_label_columns_take_the_frame_path():
    kw = _arrays(3)
    kw["extra"] = {"trajectory": np.repeat(["a", "b"], N // 2)}
    ds = Dataset.from_arrays(**kw)
    assert ds._arrays is None and ds.segments() == [(0, N // 2), (N // 2, N)]


def test_collect_writes_parquet_without_pandas(tmp_path):
    """`mfid collect ... --out F.parquet` imports neither pandas nor scipy.signal (CLI start-up)."""
    code = ("import sys; from mfid.cli import main; rc = main(['collect', '--controller', 'mfctc', '--scenario', 'paper-b', '--duration', '0.05', '--out', %r]); "
            "print(rc, 'pandas' in sys.modules, 'scipy.signal' in sys.modules)" % str(tmp_path / "F.parquet"))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-3:] == ["0", "False", "False"], r.stdout
    ds = read_dataset(tmp_path / "F.parquet")
    assert ds.N == 50 and ds.has("true_q_1") and ds.has("true_J_err")
