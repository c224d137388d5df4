"""Dataset type, file round trips, schema checks and atomic writes (mfid.io)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mfid._version import __version__
from mfid.errors import DatasetError, MfidError
from mfid.io import Dataset, read_dataset, sidecar_path, summarize, validate_frame
from mfid.text import format_summary

SHARED_DATA = (Path(__file__).parents[1] / ".." / "shared" / "data").resolve()
DT = 1e-3  # s, sample period of the synthetic logs
SUMMARY_RTOL = 1e-12  # relative tolerance on summary statistics of exact time grids
SUFFIXES = [".csv", ".csv.gz", ".parquet"]


def make_dataset(N: int = 50, n: int = 3, m: int = 2, seed: int = 0) -> Dataset:
    """Synthetic log with every block, ground truth and numpy-typed metadata."""
    rng = np.random.default_rng(seed)
    Q, QD, QDD, TAU, QDES = (rng.standard_normal((N, n)) for _ in range(5))
    X, XDES = rng.standard_normal((N, m)), rng.standard_normal((N, m))
    return Dataset.from_arrays(
        q=Q, qd=QD, tau=TAU, t=np.arange(N) * DT, qdd=QDD, x=X, x_des=XDES, q_des=QDES,
        extra={"true_q": Q + 1e-3, "true_J_err": rng.random(N), "label": np.array(["a"] * N)},
        meta={"robot": "planar3", "dt": np.float64(DT), "seed": np.int64(seed),
              "noise": {"q": 1e-4, "levels": np.array([1.0, 2.0])}, "source": "simulated"},
    )


def write_text(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


# ---------------------------------------------------------------- the Dataset type
def test_from_arrays_blocks_shapes_and_values():
    ds = make_dataset(N=50, n=3, m=2)
    assert (ds.n, ds.N, ds.m, len(ds)) == (3, 50, 2, 50)
    for name, shape in [("q", (50, 3)), ("qd", (50, 3)), ("qdd", (50, 3)), ("tau", (50, 3)),
                        ("q_des", (50, 3)), ("x", (50, 2)), ("x_des", (50, 2)), ("t", (50,))]:
        value = getattr(ds, name)
        assert value.shape == shape and value.dtype == np.float64, name
        assert ds.has(name)
    np.testing.assert_array_equal(ds.q[:, 0], ds.frame["q_1"].to_numpy())
    assert ds.columns[:4] == ["t", "q_1", "q_2", "q_3"]
    assert ds.meta == {"robot": "planar3", "dt": DT, "seed": 0, "source": "simulated",
                       "noise": {"q": 1e-4, "levels": [1.0, 2.0]}}
    assert type(ds.meta["seed"]) is int


def test_optional_blocks_absent_are_none():
    Q = np.zeros((4, 2))
    ds = Dataset.from_arrays(q=Q, qd=Q, tau=Q)
    assert ds.t is None and ds.qdd is None and ds.x is None and ds.x_des is None and ds.q_des is None
    assert ds.m == 0 and ds.meta == {} and not ds.has("qdd") and not ds.has("t")


def test_true_block_and_single_column():
    ds = make_dataset(N=20, n=3)
    np.testing.assert_array_equal(ds.true("q"), ds.q + 1e-3)
    assert ds.true("q").shape == (20, 3) and ds.true("J_err").shape == (20,)
    with pytest.raises(DatasetError, match=r"no ground-truth column true_qdd.*true_q_1"):
        ds.true("qdd")


def test_accessors_are_copies():
    ds = make_dataset()
    ds.q[:] = 99.0
    frame = ds.frame
    frame["q_1"] = 99.0
    meta = ds.meta
    meta["noise"]["q"] = 99.0
    assert not np.any(ds.q == 99.0)
    assert ds.meta["noise"]["q"] == 1e-4
    q = ds.q
    q += 1.0  # arrays are writable, not read-only views


def test_slice_split_with_columns():
    ds = make_dataset(N=10)
    part = ds.slice(2, 5)
    np.testing.assert_array_equal(part.q, ds.q[2:5])
    assert part.meta == ds.meta and part.N == 3
    train, test = ds.split(0.7)
    assert (train.N, test.N) == (7, 3)
    np.testing.assert_array_equal(np.vstack([train.tau, test.tau]), ds.tau)
    with pytest.raises(DatasetError, match="split fraction"):
        ds.split(1.0)

    bare = Dataset.from_arrays(q=ds.q, qd=ds.qd, tau=ds.tau, extra={"label": np.arange(10)})
    derived = bare.with_columns(qdd=2 * ds.qd, t=ds.t)
    np.testing.assert_array_equal(derived.qdd, 2 * ds.qd)
    assert derived.columns == (["t"] + [f"{b}_{j}" for b in ("q", "qd", "qdd", "tau")
                                        for j in (1, 2, 3)] + ["label"])
    replaced = derived.with_columns(qdd=np.zeros((10, 3)))
    np.testing.assert_array_equal(replaced.qdd, 0.0)
    assert not derived.with_columns(qdd=None).has("qdd")
    with pytest.raises(DatasetError, match="missing column qdd_3"):
        bare.with_columns(qdd=np.zeros((10, 2)))
    with pytest.raises(DatasetError, match=r"qdd must have shape \(10, k\)"):
        bare.with_columns(qdd=np.zeros(10))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q=np.zeros(5)), r"q must be a 2-D \(N, n\) array"),
        (dict(tau=np.zeros((4, 2))), r"tau must be a 2-D \(5, k\) array"),
        (dict(tau=np.zeros((5, 3))), r"inconsistent joint count: column tau_3"),
        (dict(qd=np.full((5, 2), np.nan)), r"column qd_1 has NaN .* row 0"),
        (dict(t=np.array([0, 1, 2, 2, 3.0])), r"column t is not strictly monotonic at row 3"),
        (dict(t=np.zeros(4)), r"t must have shape \(5,\)"),
        (dict(meta={"bad": object()}), r"JSON-serialisable"),
        (dict(meta={"noise": float("nan")}), r"JSON-serialisable"),
        (dict(extra={"q_1": np.zeros(5)}), r"standard column"),
    ],
)
def test_from_arrays_rejects_bad_input(kwargs, match):
    args = dict(q=np.zeros((5, 2)), qd=np.zeros((5, 2)), tau=np.zeros((5, 2)))
    args.update(kwargs)
    with pytest.raises(DatasetError, match=match):
        Dataset.from_arrays(**args)


def test_validate_frame_returns_float_copy():
    frame = pd.DataFrame({"q_1": [1, 2], "qd_1": [0, 0], "tau_1": ["3", "4"], "note": ["a", "b"]})
    out = validate_frame(frame, source="mine")
    assert all(out[c].dtype == np.float64 for c in ("q_1", "qd_1", "tau_1"))
    assert list(out["note"]) == ["a", "b"] and frame["q_1"].dtype == np.int64
    with pytest.raises(DatasetError, match=r"^mine: duplicate column q_1"):
        validate_frame(pd.DataFrame([[1, 2, 3, 4]], columns=["q_1", "q_1", "qd_1", "tau_1"]), "mine")
    assert issubclass(DatasetError, MfidError) and issubclass(DatasetError, ValueError)


def test_trajectory_column_allows_time_restarts_only_between_runs():
    z = np.zeros((4, 1))
    ok = Dataset.from_arrays(q=z, qd=z, tau=z, t=[0.0, 0.1, 0.0, 0.1], extra={"trajectory": np.array(list("aabb"))})
    assert summarize(ok)["segments"] == 2 and summarize(ok)["duration"] == pytest.approx(0.2)
    with pytest.raises(DatasetError, match=r"monotonic at row 2"):
        Dataset.from_arrays(q=z, qd=z, tau=z, t=[0.0, 0.1, 0.0, 0.1], extra={"trajectory": np.array(list("aaab"))})


# ---------------------------------------------------------------- files
@pytest.mark.parametrize("suffix", SUFFIXES)
def test_round_trip_is_exact(tmp_path, suffix):
    ds = make_dataset(N=40)
    # values whose shortest decimal form is long, tiny, large (below MAX_MAGNITUDE) or subnormal
    tau = ds.tau
    tau[:4, 0] = [1 / 3, 5e-324, 9.876543210987654e11, -0.1 - 0.2]
    ds = ds.with_columns(tau=tau)
    path = ds.write(tmp_path / f"log{suffix}")
    assert path == tmp_path / f"log{suffix}" and path.is_file()
    back = read_dataset(path)
    for name in ("t", "q", "qd", "qdd", "tau", "x", "x_des", "q_des"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name), err_msg=name)
    np.testing.assert_array_equal(back.true("q"), ds.true("q"))
    assert back.columns == ds.columns and list(back.frame["label"]) == ["a"] * 40
    assert back.meta == {**ds.meta, "mfid_version": __version__}
    assert back.path == path
    assert sidecar_path(path).is_file() == (suffix != ".parquet")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [path.name] + ([sidecar_path(path).name] if suffix != ".parquet" else []))


def test_sidecar_and_parquet_metadata_locations(tmp_path):
    ds = make_dataset()
    csv_path = ds.write(tmp_path / "a.csv.gz")
    assert (tmp_path / "a.csv.gz.meta.json").is_file()
    assert json.loads((tmp_path / "a.csv.gz.meta.json").read_text())["robot"] == "planar3"
    pq_path = ds.write(tmp_path / "a.parquet")
    assert json.loads(pq.read_schema(pq_path).metadata[b"mfid"])["robot"] == "planar3"
    sidecar_path(csv_path).unlink()
    assert read_dataset(csv_path).meta == {}  # nothing invented without a sidecar
    write_text(tmp_path, "a.csv.gz.meta.json", "{not json")
    with pytest.raises(DatasetError, match=r"a\.csv\.gz\.meta\.json: invalid JSON"):
        read_dataset(csv_path)
    write_text(tmp_path, "a.csv.gz.meta.json", "[1, 2]")
    with pytest.raises(DatasetError, match=r"expected a JSON object"):
        read_dataset(csv_path)


HEADER = "t,q_1,q_2,qd_1,qd_2,tau_1,tau_2\n"
ROWS = ["0.0,0.1,0.2,0,0,1,2\n", "0.1,0.1,0.2,0,0,1,2\n", "0.2,0.1,0.2,0,0,1,2\n"]

# (file name, content, regex the message must match); the message must also name the file
BAD_FILES = [
    ("empty.csv", b"", r"empty file"),
    ("header_only.csv", HEADER, r"empty table: a header but no data rows"),
    ("binary.csv", bytes(range(256)) * 8, r"not a table"),
    ("binary.csv.gz", bytes(range(256)) * 8, r"not a table"),
    ("binary.parquet", b"PAR1" + bytes(range(256)), r"not a table"),
    ("object.csv", '{"q_1": [1, 2], "qd_1": [0, 0], "tau_1": [3, 4]}\n', r"not a table"),
    ("junk.csv", "hello\nworld\n", r"not a table.*'hello'"),
    ("semicolons.csv", HEADER.replace(",", ";") + "0;1;2;3;4;5;6\n", r"not a table"),
    ("ragged.csv", HEADER + ROWS[0] + "0.1,1,2,3,4,5,6,7\n", r"not a table"),
    ("no_tau2.csv", "t,q_1,q_2,qd_1,qd_2,tau_1\n0,1,2,3,4,5\n", r"missing column tau_2: expected q_1\.\.q_n"),
    ("no_qd.csv", "q_1,tau_1\n0,1\n", r"missing column qd_1"),
    ("q3_tau2.csv", "q_1,q_2,q_3,qd_1,qd_2,qd_3,tau_1,tau_2\n" + "0," * 7 + "0\n", r"missing column tau_3"),
    ("q2_tau3.csv", "q_1,q_2,qd_1,qd_2,tau_1,tau_2,tau_3\n" + "0," * 6 + "0\n", r"inconsistent joint count.*tau_3"),
    ("gap.csv", "q_1,q_3,qd_1,qd_2,tau_1,tau_2\n0,0,0,0,0,0\n", r"missing column q_2.*without gaps"),
    ("q0.csv", "q_0,qd_0,tau_0\n0,0,0\n", r"q_0: joints are numbered from 1"),
    ("dup.csv", HEADER.replace("qd_2", "qd_1") + ROWS[0], r"duplicate column qd_1"),
    ("nan.csv", HEADER + ROWS[0] + "0.1,0.1,0.2,0,,1,2\n", r"column qd_2 has NaN.*row 1"),
    ("nan_text.csv", HEADER + ROWS[0] + "0.1,nan,0.2,0,0,1,2\n", r"column q_1 has NaN.*row 1"),
    ("inf.csv", HEADER + ROWS[0] + ROWS[1] + "0.2,0.1,0.2,0,0,-inf,2\n", r"column tau_1 has -inf at row 2"),
    ("text.csv", HEADER + ROWS[0] + ROWS[1] + "0.2,abc,0.2,0,0,1,2\n", r"column q_1 has a non-numeric value 'abc' at row 2"),
    ("repeat.csv", HEADER + ROWS[0] + ROWS[1] + ROWS[1], r"column t is not strictly monotonic at row 2.*repeats"),
    ("backwards.csv", HEADER + ROWS[0] + ROWS[2] + ROWS[1], r"column t is not strictly monotonic at row 2.*less than"),
    ("log.xlsx", b"PK", r"unsupported file suffix '\.xlsx'"),
    ("log.json", "{}", r"unsupported file suffix '\.json'"),
]


@pytest.mark.parametrize("name, content, match", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_files_raise_one_line_errors(tmp_path, name, content, match):
    path = write_text(tmp_path, name, content)
    with pytest.raises(DatasetError, match=match) as info:
        read_dataset(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(DatasetError, match=r"nope\.csv: dataset file not found"):
        read_dataset(tmp_path / "nope.csv")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(DatasetError, match=r"is not a file"):
        read_dataset(tmp_path / "dir.csv")
    with pytest.raises(DatasetError, match=r"cannot write .*missing"):
        make_dataset().write(tmp_path / "missing" / "log.csv")


def test_parquet_duplicate_columns(tmp_path):
    path = tmp_path / "dup.parquet"
    col = pa.array([0.0, 1.0])
    pq.write_table(pa.table([col] * 4, names=["q_1", "qd_1", "tau_1", "q_1"]), path)
    with pytest.raises(DatasetError, match=r"dup\.parquet: duplicate column q_1"):
        read_dataset(path)


def test_parquet_without_mfid_metadata_and_extra_columns(tmp_path):
    path = tmp_path / "plain.parquet"
    pd.DataFrame({"q_1": [0.0, 1.0], "qd_1": [0.0, 0.0], "tau_1": [1.0, 2.0], "tau_motor_1": [3, 4]}).to_parquet(path)
    ds = read_dataset(path)
    assert ds.meta == {} and ds.n == 1 and "tau_motor_1" in ds.columns


# ---------------------------------------------------------------- atomic writes
def _snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _fail_halfway(obj, target, *args, **kwargs):
    """Stand-in for ``DataFrame.to_csv(self, path)`` / ``pq.write_table(table, path)``."""
    Path(target).write_bytes(b"partial")
    raise RuntimeError("disk full")


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_failed_write_leaves_old_file_and_no_temporary(tmp_path, monkeypatch, suffix):
    target = make_dataset(seed=1).write(tmp_path / f"log{suffix}")
    before = _snapshot(tmp_path)
    if suffix == ".parquet":
        monkeypatch.setattr(pq, "write_table", _fail_halfway)
    else:
        monkeypatch.setattr(pd.DataFrame, "to_csv", _fail_halfway)
    with pytest.raises(RuntimeError, match="disk full"):
        make_dataset(seed=2).write(target)
    assert _snapshot(tmp_path) == before


def test_failed_sidecar_write_leaves_old_pair(tmp_path, monkeypatch):
    import mfid.io.formats as formats_module

    target = make_dataset(seed=1).write(tmp_path / "log.csv")
    before = _snapshot(tmp_path)

    def broken(tmp, text):
        Path(tmp).write_text(text[:5])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(formats_module, "_write_sidecar", broken)
    with pytest.raises(DatasetError, match=r"cannot write .*log\.csv: No space left"):
        make_dataset(seed=2).write(target)
    assert _snapshot(tmp_path) == before
    np.testing.assert_array_equal(read_dataset(target).q, make_dataset(seed=1).q)


# ---------------------------------------------------------------- summary
def test_summarize_values_and_json():
    ds = make_dataset(N=11, n=3, m=2)
    s = summarize(ds)
    assert json.loads(json.dumps(s)) == s
    assert (s["joints"], s["samples"], s["task_dim"], s["segments"]) == (3, 11, 2, 1)
    assert s["duration"] == pytest.approx(10 * DT, rel=SUMMARY_RTOL)
    assert s["sampling"]["rate_hz"] == pytest.approx(1 / DT, rel=1e-9)
    assert s["sampling"]["dt_min"] == pytest.approx(DT, rel=1e-9)
    assert s["present"] == {"t": True, "qdd": True, "x": True, "x_des": True, "q_des": True}
    assert s["ranges"]["q"]["min"] == ds.q.min(axis=0).tolist()
    assert s["ranges"]["x"]["max"] == ds.x.max(axis=0).tolist()
    assert s["ground_truth"] == ["true_q_1", "true_q_2", "true_q_3", "true_J_err"]
    assert s["extra_columns"] == ["label"] and s["path"] is None
    text = format_summary(s)
    assert "3 joints, 11 samples" in text and "tau [N m]" in text and "planar3" in text


def test_summarize_without_time():
    z = np.zeros((3, 2))
    s = summarize(Dataset.from_arrays(q=z, qd=z, tau=z))
    assert s["duration"] is None and s["sampling"] is None and s["present"]["t"] is False
    assert "no t column" in format_summary(s)


# ---------------------------------------------------------------- shared real logs
REAL_LOGS = [  # file, n, has t, has qdd
    ("panda_gaz2019_exciting.csv.gz", 7, True, False),
    ("sarcos_inv_test.csv.gz", 7, False, True),
    ("ur10_picknplace.csv.gz", 6, False, True),
    ("delan_2link_characters.csv.gz", 2, True, True),
]


@pytest.mark.skipif(not SHARED_DATA.is_dir(), reason=f"shared real logs not found at {SHARED_DATA}")
@pytest.mark.parametrize("name, n, has_t, has_qdd", REAL_LOGS, ids=[r[0] for r in REAL_LOGS])
def test_real_logs_load(name, n, has_t, has_qdd):
    ds = read_dataset(SHARED_DATA / name)
    assert ds.n == n and ds.N > 1000 and ds.meta == {}
    assert ds.has("t") == has_t and ds.has("qdd") == has_qdd
    assert ds.tau.shape == (ds.N, n)
    s = summarize(ds)
    assert (s["duration"] is None) == (not has_t)
    if name.startswith("delan"):  # extra columns kept, not taken for tau joints
        assert {"trajectory", "tau_inertial_1", "M_11"} <= set(ds.columns)
        np.testing.assert_array_equal(ds.tau[:, 0], ds.frame["tau_1"].to_numpy())
        assert s["segments"] == 20 and "tau_inertial_1" in s["extra_columns"]


# ---------------------------------------------------------------- hostile files (issue 11)
def _meta_csv(tmp_path, meta, N=5, dt=DT):
    ds = Dataset.from_arrays(q=np.zeros((N, 1)), qd=np.zeros((N, 1)), tau=np.zeros((N, 1)), t=np.arange(N) * dt)
    path = ds.write(tmp_path / "log.csv")
    sidecar_path(path).write_text(json.dumps(meta))
    return path


@pytest.mark.parametrize("meta, match", [
    ({"dt": 0}, r"metadata dt = 0; expected .*positive"),
    ({"dt": -0.001}, r"metadata dt = -0.001; expected .*positive"),
    ({"dt": "0.001"}, r"metadata dt is '0.001' \(str\); expected .*JSON number"),
    ({"dt": True}, r"metadata dt is True"),
    ({"dt": 0.002}, r"metadata dt = 0.002 s contradicts column t, whose median step is 0.001 s"),
    ({"tau_hold": "foh"}, r"metadata tau_hold = 'foh' is unknown; expected 'zoh'"),
    ({"n": 3}, r"metadata n = 3 but the columns describe n = 1"),
])
def test_bad_metadata_is_refused_naming_the_key(tmp_path, meta, match):
    path = _meta_csv(tmp_path, meta)
    with pytest.raises(DatasetError, match=match) as info:
        read_dataset(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_metadata_dt_agreeing_with_t_and_zoh_are_accepted(tmp_path):
    path = _meta_csv(tmp_path, {"dt": DT * (1 + 1e-9), "tau_hold": "zoh", "n": 1})
    assert read_dataset(path).meta["tau_hold"] == "zoh"


def test_writing_a_dataset_whose_dt_contradicts_t_is_refused(tmp_path):
    ds = make_dataset(N=20)
    every_other = ds.select(np.arange(0, 20, 2))  # t steps 2 ms, metadata still says 1 ms
    with pytest.raises(DatasetError, match="contradicts column t"):
        every_other.write(tmp_path / "half.csv")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", [1e300, -1e13, 1.7976931348623157e308])
def test_huge_values_are_refused(tmp_path, value):
    text = f"t,q_1,qd_1,tau_1\n0,0,0,0\n0.001,0,0,{value!r}\n0.002,0,0,0\n"
    with pytest.raises(DatasetError, match=r"column tau_1 has .*beyond \+-1e\+12 at row 1 .*units"):
        read_dataset(write_text(tmp_path, "huge.csv", text))


def test_truncated_gzip_is_a_dataset_error(tmp_path):
    path = make_dataset(N=2000).write(tmp_path / "log.csv.gz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"log\.csv\.gz: damaged or truncated gzip file"):
        read_dataset(path)


def test_one_row_log_is_refused(tmp_path):
    path = write_text(tmp_path, "one.csv", "t,q_1,qd_1,tau_1\n0,0,0,0\n")
    with pytest.raises(DatasetError, match=r"one\.csv: only 1 data row; a log needs at least 2"):
        read_dataset(path)


def test_flipped_byte_in_a_parquet_page_is_detected(tmp_path):
    ds = make_dataset(N=200)
    path = ds.write(tmp_path / "log.parquet")
    data = bytearray(path.read_bytes())
    value = ds.tau[37, 1]
    at = bytes(data).find(np.float64(value).tobytes())
    assert at > 0, "value not stored verbatim: cannot aim the flip"
    data[at + 3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match=r"log\.parquet: damaged Parquet file: a data page fails its checksum"):
        read_dataset(path)


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("labels", [["run-a"] * 3 + ["run-b"] * 3, ["1", "1", "x", "x", "2", "2"]])
def test_string_run_labels_are_kept(tmp_path, suffix, labels):
    N = len(labels)
    starts = [i for i in range(N) if i == 0 or labels[i] != labels[i - 1]]
    t = np.array([i - max(s for s in starts if s <= i) for i in range(N)]) * DT  # t restarts per run
    ds = Dataset.from_arrays(q=np.zeros((N, 1)), qd=np.zeros((N, 1)), tau=np.zeros((N, 1)), t=t,
                             extra={"trajectory": np.array(labels)})
    back = read_dataset(ds.write(tmp_path / f"log{suffix}"))
    assert [str(v) for v in back.frame["trajectory"]] == labels
    assert back.segments() == [(0, 2), (2, 4), (4, 6)] if labels[2] == "x" else [(0, 3), (3, 6)]


def test_empty_run_label_is_refused(tmp_path):
    text = "t,q_1,qd_1,tau_1,trajectory\n0,0,0,0,a\n0.001,0,0,0,\n0.002,0,0,0,a\n"
    with pytest.raises(DatasetError, match=r"column trajectory has an empty label at row 1"):
        read_dataset(write_text(tmp_path, "labels.csv", text))


def test_csv_sidecar_is_renamed_before_the_data(tmp_path, monkeypatch):
    import mfid.io.files as files_module

    order = []
    real = files_module.os.replace

    def spy(src, dst):
        order.append(Path(dst).name)
        real(src, dst)

    monkeypatch.setattr(files_module.os, "replace", spy)
    make_dataset().write(tmp_path / "log.csv")
    assert order == ["log.csv.meta.json", "log.csv"]


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz"])
def test_run_labels_that_look_missing_are_kept_as_text(tmp_path, suffix):
    labels = ["NA"] * 2 + ["None"] * 2 + ["null"] * 2
    z = np.zeros((6, 1))
    t = np.array([0, 1, 0, 1, 0, 1.0]) * DT
    ds = Dataset.from_arrays(q=z, qd=z, tau=z, t=t, extra={"trajectory": np.array(labels)})
    back = read_dataset(ds.write(tmp_path / f"log{suffix}"))
    assert list(back.frame["trajectory"]) == labels and back.segments() == [(0, 2), (2, 4), (4, 6)]


def test_parquet_refuses_a_column_of_mixed_types(tmp_path):
    z = np.zeros((2, 1))
    ds = Dataset.from_arrays(q=z, qd=z, tau=z, extra={"trajectory": np.array([1, "a"], dtype=object)})
    with pytest.raises(DatasetError, match=r"cannot write .*log\.parquet: .*one value type per column"):
        ds.write(tmp_path / "log.parquet")
    assert list(tmp_path.iterdir()) == []
    assert list(read_dataset(ds.write(tmp_path / "log.csv")).frame["trajectory"]) == ["1", "a"]
