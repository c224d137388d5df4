"""The hostile-input corpus of issue 11: every case makes its files in a fresh folder and returns the
library call and the ``mfid`` command line to try (run by validation/hostile_inputs.py and, in the
suite, by tests/test_hostile_inputs.py).  The faults needing other processes or threads are in
validation/_hostile_faults.py.

Classes: numba cache, dataset file, parquet, units, unexcited data, settings, model file, output path,
URDF, third-party output, resource caps, concurrency, signals.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from mfid._native import quiet_native_output  # noqa: E402
from mfid.io import Dataset, read_dataset, sidecar_path  # noqa: E402
from mfid.io.excitation_check import require_excitation  # noqa: E402
from mfid.io.files import is_temporary  # noqa: E402
from mfid.io.units_check import require_units  # noqa: E402
from mfid.models import DynamicsInformedModel, PhysicalModel, load_model  # noqa: E402
from mfid.models.budget import check_parameter_budget, parameter_count  # noqa: E402
from mfid.regressors import DynamicsInformedRegressor  # noqa: E402
from mfid.robots import load_robot, planar2_urdf  # noqa: E402

DT = 1e-3  # s, sample time of the generated logs
DEG = 180 / np.pi
SUBPROCESS_TIMEOUT = 120  # s


@dataclass
class Case:
    """One hostile input.  ``make(folder)`` writes the files and returns ``(library call or None, CLI
    arguments or None)``; ``expected``: "error" (an MfidError; exit 2, one stderr line), "ok" (exit 0),
    "warning" (exit 0 with an ``mfid: warning`` line), "json" (exit 0, stdout one standard JSON object and
    nothing else) or a promise about a fault, checked on the files by ``check`` (None: kept)."""

    klass: str
    name: str
    expected: str
    make: Callable[[Path], tuple]
    check: Callable[[Path], str | None] | None = None
    subprocess: bool = False  # run the CLI in a fresh interpreter (else in-process through mfid.cli.main)
    suite: str | None = None  # the test file that runs this fault in the suite (else tests/test_hostile_inputs.py)


# ----------------------------------------------------------------------------- inputs
def _log(N=600, n=2, q_scale=1.0, qd_scale=1.0, with_t=True, meta=None, lock=()) -> Dataset:
    """A planar2 log of sinusoidal motion, torques from the true inverse dynamics; joints in ``lock`` held."""
    robot = load_robot("planar2")
    t = np.arange(N) * DT
    w = np.array([2.0, 3.0])[:n]
    q, qd, qdd = np.sin(np.outer(t, w)), w * np.cos(np.outer(t, w)), -(w**2) * np.sin(np.outer(t, w))
    for j in lock:
        q[:, j], qd[:, j], qdd[:, j] = 0.3, 0.0, 0.0
    tau = robot.inverse_dynamics(q, qd, qdd)
    return Dataset.from_arrays(q=q * q_scale, qd=qd * qd_scale, qdd=qdd, tau=tau, t=t if with_t else None,
                               meta={"robot": "planar2", **(meta or {})})


def _csv(folder: Path, name="log.csv", **kw) -> Path:
    return _log(**kw).write(folder / name)


def _with_meta(folder: Path, meta: dict) -> Path:
    path = _csv(folder)
    sidecar_path(path).write_text(json.dumps({"robot": "planar2", **meta}))
    return path


def _text(folder: Path, name: str, text: str | bytes) -> Path:
    path = folder / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def zero_model() -> DynamicsInformedModel:
    reg = DynamicsInformedRegressor(2, "linear")
    return DynamicsInformedModel(reg, np.zeros(reg.p))


def _model_file(folder: Path, edit=None, name="model.json") -> Path:
    d = json.loads(json.dumps(zero_model().to_dict()))
    if edit is not None:
        edit(d)
    return _text(folder, name, json.dumps(d))


def physical_model_file(folder: Path, urdf: Path | None = None, zero=False, name="physical.json") -> Path:
    robot = load_robot(str(urdf) if urdf else "planar2")
    names = [f"pi{k}" for k in range(10 * robot.n)] + [f"{b}[{j + 1}]" for b in ("fv", "fc", "offset", "armature")
                                                        for j in range(robot.n)]
    params = np.concatenate([robot.inertial_parameters() * (0.0 if zero else 1.0), np.zeros(4 * robot.n)])
    return PhysicalModel(robot, params, names, consistent=True).save(folder / name)


def _urdf(folder: Path, edit, name="robot.urdf") -> Path:
    return _text(folder, name, edit(planar2_urdf()))


def _identify(path, method="rls", *extra, out="m.json"):
    folder = Path(path).parent
    robot = ["--robot", "planar2"] if method in ("ols", "wls", "physical") else []
    return ["identify", str(path), "--method", method, *robot, *extra, "--out", str(folder / out)]


# ----------------------------------------------------------------------------- case factories
def _cli(klass, name, make_args, expected="error", check=None, subprocess=False) -> Case:
    """A CLI-only case: ``make_args(folder)`` writes the files and returns the arguments."""
    return Case(klass, name, expected, lambda f: (None, make_args(f)), check, subprocess)


def _dataset(name, make_file, expected="error", klass="dataset file") -> Case:
    def make(folder):
        path = make_file(folder)
        return (lambda: read_dataset(path)), ["inspect", str(path)]

    return Case(klass, name, expected, make)


def _units(name, command, **kw) -> Case:
    def make(folder):
        path = _csv(folder, **kw)
        args = (_identify(path, "rls") if command == "identify" else
                ["validate", str(_model_file(folder)), str(path)] if command == "validate" else ["inspect", str(path)])
        return (lambda: require_units(read_dataset(path))), args

    return Case("units", name, "warning" if command == "inspect" else "error", make)


def _unexcited(name, method, lock):
    def make(folder):
        path = _csv(folder, "still.csv", lock=lock)
        return (lambda: require_excitation(read_dataset(path), f"method {method}")), _identify(path, method)

    return Case("unexcited data", name, "error", make)


def _model(name, edit) -> Case:
    def make(folder):
        model = _model_file(folder, edit)
        return (lambda: load_model(model)), ["validate", str(model), str(_csv(folder))]

    return Case("model file", name, "error", make)


def _urdf_case(name, edit, klass="URDF") -> Case:
    def make(folder):
        urdf = _urdf(folder, edit)
        return (lambda: load_robot(str(urdf))), ["collect", "--robot", str(urdf), "--duration", "0.05",
                                                  "--out", str(folder / "sim.csv")]

    return Case(klass, name, "error", make)


# ----------------------------------------------------------------------------- files, output paths
def _flip_parquet(folder: Path) -> Path:
    ds = _log()
    path = ds.write(folder / "log.parquet")
    data = bytearray(path.read_bytes())
    at = bytes(data).find(np.float64(ds.tau[100, 1]).tobytes())
    data[at + 3] ^= 0xFF
    path.write_bytes(bytes(data))
    return path


def _truncated_gz(folder: Path) -> Path:
    path = _csv(folder, "log.csv.gz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def _labels(folder: Path, labels=("a", "a", "a", "b", "b", "b"), suffix=".csv") -> Path:
    ds = _log(N=6).with_columns(trajectory=np.array(labels, dtype=object))
    return ds.with_columns(t=np.array([0, 1, 2, 0, 1, 2]) * DT).write(folder / f"runs{suffix}")


def _overwrite_input(folder: Path):
    data = _keep(folder, _csv(folder))
    return (lambda: zero_model().save(data)), _identify(data, out="log.csv")


def _over_notes(folder: Path):
    notes = _keep(folder, _text(folder, "notes.json", '{"my": "notes"}'))
    return (lambda: zero_model().save(notes)), _identify(_csv(folder), out="notes.json")


def _umask_save(folder: Path):
    def run():
        old = os.umask(0o022)
        try:
            mode = zero_model().save(folder / "m.json").stat().st_mode & 0o777
        finally:
            os.umask(old)
        if mode != 0o644:
            raise RuntimeError(f"mode {mode:o} under umask 022")
        return f"mode {mode:o}"

    return run, None


def _export(model: Path, out: Path, fmt="urdf") -> list[str]:
    return ["export", str(model), "--format", fmt, "--out", str(out)]


def _export_onto_folder(folder: Path) -> list[str]:
    (folder / "out.urdf").mkdir()
    return _export(physical_model_file(folder), folder / "out.urdf")


def _no_orphan_sidecar(folder: Path) -> str | None:
    left = [p.name for p in folder.iterdir() if p.name.endswith(".friction.json") or is_temporary(p)]
    return f"left behind: {left}" if left else None


def _keep(folder: Path, path: Path) -> Path:
    """``path``, with a copy of its bytes kept as ``<name>.original`` for :func:`_intact`."""
    (folder / f"{path.name}.original").write_bytes(path.read_bytes())
    return path


def _intact(folder: Path, name: str) -> str | None:
    same = (folder / name).read_bytes() == (folder / f"{name}.original").read_bytes()
    return None if same else f"{name} overwritten"


def _export_over_source(folder: Path) -> list[str]:
    urdf = _keep(folder, _urdf(folder, lambda t: t))
    return _export(physical_model_file(folder, urdf), urdf)


def _out_under_a_file(folder: Path) -> list[str]:
    data = _csv(folder)
    _text(folder, "plain", "a file, not a folder")
    return _identify(data, out="plain/m.json")


# ----------------------------------------------------------------------------- resources
def _wide(folder: Path, n: int, *extra: str, method="rls") -> list[str]:
    """An ``n``-joint log of 400 samples (every joint moving) and the identify command on it."""
    N = 400
    t = np.arange(N) * DT
    q = np.sin(np.outer(t, 1.0 + 0.1 * np.arange(n)))
    path = Dataset.from_arrays(q=q, qd=np.gradient(q, t, axis=0), tau=q, t=t).write(folder / "wide.csv")
    return _identify(path, method, *extra)


# ----------------------------------------------------------------------------- third-party output
def _native_banner(folder: Path):
    def run():
        with quiet_native_output() as said:
            os.write(1, b"SCS v3 banner on fd 1\n")
            os.write(2, b"urdfdom: warning on fd 2\n")
        if said != ["SCS v3 banner on fd 1", "urdfdom: warning on fd 2"]:
            raise RuntimeError(f"captured {said}")
        return "captured both lines"

    return run, None


def _batch_json(folder: Path) -> list[str]:
    return _identify(_csv(folder), "batch", "--json")


def _library_error(call) -> Callable[[Path], tuple]:
    return lambda folder: (lambda: call(folder), None)


# ----------------------------------------------------------------------------- the corpus
def file_cases() -> list[Case]:
    """The corpus without the faults of validation/_hostile_faults.py, in table order."""
    limitless = '<limit lower="-3.141592653589793" upper="3.141592653589793" effort="18.0" velocity="10.0"/>'
    return [
        _dataset("truncated .csv.gz", _truncated_gz),
        _dataset("a 1e300 torque", lambda f: _text(f, "huge.csv", "t,q_1,qd_1,tau_1\n0,0,0,0\n0.001,0,0,1e300\n"
                                                                    "0.002,0,0,0\n")),
        _dataset("metadata dt = 0", lambda f: _with_meta(f, {"dt": 0})),
        _dataset("metadata dt = -0.001", lambda f: _with_meta(f, {"dt": -0.001})),
        _dataset("metadata dt = \"1ms\" (text)", lambda f: _with_meta(f, {"dt": "1ms"})),
        _dataset("metadata dt contradicts t (2x)", lambda f: _with_meta(f, {"dt": 2 * DT})),
        _dataset("unknown tau_hold", lambda f: _with_meta(f, {"tau_hold": "foh"})),
        _dataset("one-row log", lambda f: _text(f, "one.csv", "t,q_1,qd_1,tau_1\n0,0,0,0\n")),
        _dataset("empty run label", lambda f: _text(f, "lab.csv", "t,q_1,qd_1,tau_1,trajectory\n0,0,0,0,a\n"
                                                                   "0.001,0,0,0,\n0.002,0,0,0,a\n")),
        _dataset("text in a number column", lambda f: _text(f, "txt.csv", "t,q_1,qd_1,tau_1\n0,0,0,0\n"
                                                                           "0.001,0,zero,0\n0.002,0,0,0\n")),
        _dataset("string run labels (valid)", _labels, expected="ok"),
        Case("dataset file", "run labels \"NA\" and \"None\" (valid, kept as text)", "ok",
             lambda f: ((lambda p: (lambda: read_dataset(p)))(_labels(f, ("NA",) * 3 + ("None",) * 3)),
                        ["inspect", str(f / "runs.csv")]),
             lambda f: None if list(read_dataset(f / "runs.csv").frame["trajectory"]) == ["NA"] * 3 + ["None"] * 3
             else "labels changed"),
        _dataset("flipped byte in a Parquet data page", _flip_parquet, klass="parquet"),
        Case("parquet", "Parquet write of a label column mixing ints and strings", "error",
             _library_error(lambda f: _labels(f, (1, 1, 1, "b", "b", "b"), ".parquet"))),
        _dataset("Parquet log round trip (valid)", lambda f: _log().write(f / "ok.parquet"), "ok", "parquet"),
        _units("identify: qd in deg/s, log with t", "identify", qd_scale=DEG),
        _units("identify: qd in deg/s, log without t", "identify", qd_scale=DEG, with_t=False),
        _units("identify: q in degrees (small motion, seen through qd/dq/dt)", "identify", q_scale=DEG),
        _units("validate: qd in deg/s", "validate", qd_scale=DEG),
        _units("validate: q in degrees", "validate", q_scale=DEG),
        _units("inspect: qd in deg/s is a warning", "inspect", qd_scale=DEG),
        _unexcited("rls: constant q (every joint still)", "rls", (0, 1)),
        _unexcited("batch: joint 2 locked", "batch", (1,)),
        _unexcited("ols: joint 2 locked", "ols", (1,)),
        _unexcited("wls: joint 1 locked", "wls", (0,)),
        _unexcited("physical: constant q", "physical", (0, 1)),
        _cli("settings", "negative --eps", lambda f: _identify(_csv(f), "batch", "--eps", "-1")),
        _cli("settings", "zero --eps", lambda f: _identify(_csv(f), "batch", "--eps", "0")),
        _cli("settings", "--eps nan", lambda f: _identify(_csv(f), "batch", "--eps", "nan")),
        _model("n = 5000 in a 3 KB file", lambda d: d.update(n=5000)),
        _model("30 joints (p = 15810, 2 GB covariance)", lambda d: (d.update(n=30, joint_names=None),
                                                                    d["regressor"].update(n=30))),
        _model("NaN parameter (null)", lambda d: d["parameters"]["G"].__setitem__(0, None)),
        _model("unknown kind", lambda d: d.update(kind="magic")),
        _model("schema_version as text", lambda d: d.update(schema_version="1")),
        _model("parameter block of the wrong size", lambda d: d["parameters"]["M"].pop()),
        _model("unknown basis", lambda d: d["regressor"].update(basis="fourier:3")),
        _model("coulomb_width = 0", lambda d: d["regressor"].update(coulomb_width=0)),
        _model("coulomb_width negative", lambda d: d["regressor"].update(coulomb_width=-0.02)),
        Case("model file", "truncated JSON", "error",
             lambda f: (lambda p: ((lambda: load_model(p)), ["validate", str(p), str(_csv(f))]))(
                 _text(f, "cut.json", _model_file(f).read_text()[:200]))),
        Case("model file", "physical model file with every mass zero: export refused", "error",
             lambda f: (None, _export(physical_model_file(f, zero=True), f / "zero.urdf"))),
        Case("output path", "identify X.csv --out X.csv (model over its input)", "input intact, exit 2",
             _overwrite_input, lambda f: _intact(f, "log.csv")),
        Case("output path", "identify --out notes.json (a JSON that is not a model)", "notes intact, exit 2",
             _over_notes, lambda f: _intact(f, "notes.json")),
        _cli("output path", "identify --out an existing folder",
             lambda f: ((f / "models.json").mkdir(), _identify(_csv(f), out="models.json"))[1]),
        _cli("output path", "identify --out below a file (not a folder)", _out_under_a_file),
        _cli("output path", "identify --out in a missing folder", lambda f: _identify(_csv(f), out="no/m.json")),
        Case("output path", "model file mode under umask 022", "ok", _umask_save),
        _cli("output path", "export URDF onto a folder", _export_onto_folder, check=_no_orphan_sidecar),
        _cli("output path", "export URDF over its own source URDF", _export_over_source, check=lambda f: _intact(f, "robot.urdf")),
        Case("output path", "export --format json over its own model file", "model intact, exit 2",
             lambda f: (None, _export(_keep(f, physical_model_file(f)), f / "physical.json", "json")),
             lambda f: _intact(f, "physical.json")),
        Case("output path", "export --format c over a dataset file", "log intact, exit 2",
             lambda f: (None, _export(physical_model_file(f), _keep(f, _csv(f)), "c")), lambda f: _intact(f, "log.csv")),
        _cli("output path", "export MJCF over its own source URDF",
             lambda f: _export(physical_model_file(f, _urdf(f, lambda t: t)), f / "robot.urdf", "mjcf")),
        _urdf_case("mass=\"abc\"", lambda t: t.replace('<mass value="1.0"/>', '<mass value="abc"/>', 1)),
        _urdf_case("negative mass", lambda t: t.replace('<mass value="1.0"/>', '<mass value="-1"/>', 1)),
        _urdf_case("zero mass with inertia", lambda t: t.replace('<mass value="1.0"/>', '<mass value="0"/>', 1)),
        _urdf_case("inertia not PSD", lambda t: t.replace('ixy="0"', 'ixy="5"', 1)),
        _urdf_case("all links massless", lambda t: re.sub(r"<inertial>.*?</inertial>", "", t)),
        _urdf_case("DOCTYPE with an entity", lambda t: t.replace('<robot name="planar2">',
                                                                 '<!DOCTYPE r [<!ENTITY a "x">]><robot name="&a;">')),
        _urdf_case("negative damping", lambda t: t.replace('damping="3.0"', 'damping="-3"', 1)),
        _urdf_case("revolute joint without <limit>: urdfdom's lines folded into the one error",
                   lambda t: t.replace(limitless, "", 1), klass="third-party output"),
        Case("third-party output", "native writes on fds 1 and 2 are captured, Python output is not", "ok",
             _native_banner),
        _cli("third-party output", "identify --method batch --json (cvxpy, Clarabel): only standard JSON on stdout",
             _batch_json, expected="json"),
        _cli("third-party output", "validate --json: only standard JSON on stdout",
             lambda f: ["validate", str(_model_file(f)), str(_csv(f)), "--json"], expected="json"),
        _cli("third-party output", "a CLI error through a fresh interpreter: exit 2, one line",
             lambda f: ["inspect", str(_with_meta(f, {"dt": "1ms"}))], subprocess=True),
        Case("resource caps", "30 joints into RLS (p = 15810, 2 GB): refused before allocation", "error",
             lambda f: ((lambda: check_parameter_budget(parameter_count(30, "linear"), what="rls on 30 joints")),
                        _wide(f, 30))),
        Case("resource caps", "batch --basis trig:3 on 7 joints (p = 13321, 1.4 GB): refused before allocation",
             "error", lambda f: ((lambda: check_parameter_budget(parameter_count(7, "trig:3"), what="batch")),
                                 _wide(f, 7, "--basis", "trig:3", method="batch"))),
        _cli("resource caps", "--basis poly:99 (degree beyond the cap)", lambda f: _wide(f, 2, "--basis", "poly:99")),
        _cli("resource caps", "a 70-joint log into RLS (beyond 64 joints)", lambda f: _wide(f, 70)),
    ]


#: the first word of every class (``--only``)
CLASSES = ("numba", "dataset", "parquet", "units", "unexcited", "settings", "model", "output", "URDF", "third-party",
           "resource", "concurrency", "signals")
