"""Hostile-input corpus (issue 11): generate bad files and faults, run each through the library and
through ``python3 -m mfid`` where a CLI path exists, and tabulate what happened.

Every case is made in a fresh temporary folder.  A bad input is *handled* when the library raises an
:class:`~mfid.errors.MfidError` (or the fault is survived as promised: no planted code run, no file
lost) and the CLI exits 2 with exactly one line on stderr, in a few seconds; a valid input is
handled when it succeeds.  Cases whose fix lives in modules other than those of this corpus's first
author (``mfid/cli.py``, ``mfid/identify.py``, ``mfid/export.py``, ...) are listed too, with the
owner in the ``fix in`` column, so the table shows what is still open.

    python3 validation/hostile_inputs.py            # print the Markdown table
    python3 validation/hostile_inputs.py --write    # also write validation/results/hostile_inputs.md
    python3 validation/hostile_inputs.py --only dataset,model   # some classes
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mfid import _jit  # noqa: E402
from mfid.errors import MfidError  # noqa: E402
from mfid.io import Dataset, read_dataset, sidecar_path  # noqa: E402
from mfid.io.files import is_temporary  # noqa: E402
from mfid.io.units_check import check_units  # noqa: E402
from mfid.models import DynamicsInformedModel, PhysicalModel, load_model  # noqa: E402
from mfid.models.budget import check_parameter_budget, parameter_count  # noqa: E402
from mfid.regressors import DynamicsInformedRegressor  # noqa: E402
from mfid.robots import load_robot, planar2_urdf  # noqa: E402

sys.path.insert(0, str(ROOT / "validation"))
from _common import add_output_arguments, markdown_table, output_name, parse_args, write_result  # noqa: E402

DT = 1e-3  # s, sample time of the generated logs
CLI_TIMEOUT = 120  # s, a case taking longer is not handled
DEG = 180 / np.pi
MINE = "handled here"


@dataclass
class Case:
    """One hostile input: ``make(folder)`` writes the files and returns the library call and CLI arguments."""

    klass: str
    name: str
    expected: str  # "error" (MfidError, exit 2 one line), "ok", or a fault promise checked by `check`
    make: Callable[[Path], tuple[Callable[[], object] | None, list[str] | None]]
    check: Callable[[Path], str | None] | None = None  # after both runs: None if the promise held, else why not
    owner: str = MINE


# ----------------------------------------------------------------------------- inputs
def _log(N=600, n=2, qd_scale=1.0, with_t=True, meta=None) -> Dataset:
    """A planar2 log of sinusoidal motion, torques from the true inverse dynamics."""
    robot = load_robot("planar2")
    t = np.arange(N) * DT
    w = np.array([2.0, 3.0])[:n]
    q = np.sin(np.outer(t, w))
    qd = w * np.cos(np.outer(t, w))
    qdd = -(w**2) * np.sin(np.outer(t, w))
    tau = robot.inverse_dynamics(q, qd, qdd)
    return Dataset.from_arrays(q=q, qd=qd * qd_scale, qdd=qdd, tau=tau, t=t if with_t else None,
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


def _model_dict() -> dict:
    reg = DynamicsInformedRegressor(2, "linear")
    model = DynamicsInformedModel(reg, np.zeros(reg.p))
    return json.loads(json.dumps(model.to_dict()))


def _model_file(folder: Path, edit=None, name="model.json") -> Path:
    d = _model_dict()
    if edit is not None:
        edit(d)
    path = folder / name
    path.write_text(json.dumps(d))
    return path


def _urdf(folder: Path, edit) -> Path:
    return _text(folder, "robot.urdf", edit(planar2_urdf()))


def _with_check(case: Case, check) -> Case:
    case.check = check
    return case


def _inspect(path):
    return ["inspect", str(path)]


def _dataset_case(name, make_file, owner=MINE, expected="error"):
    def make(folder):
        path = make_file(folder)
        return (lambda: read_dataset(path)), _inspect(path)

    return Case("dataset file", name, expected, make, owner=owner)


def _model_case(name, edit):
    def make(folder):
        model = _model_file(folder, edit)
        data = _csv(folder)
        return (lambda: load_model(model)), ["validate", str(model), str(data)]

    return Case("model file", name, "error", make)


def _urdf_case(name, edit):
    def make(folder):
        urdf = _urdf(folder, edit)
        return (lambda: load_robot(str(urdf))), ["collect", "--robot", str(urdf), "--duration", "0.05",
                                                  "--out", str(folder / "sim.csv")]

    return Case("URDF", name, "error", make)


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


def _labels(folder: Path, labels=("a", "a", "a", "b", "b", "b")) -> Path:
    ds = _log(N=6).with_columns(trajectory=np.array(labels))
    return ds.with_columns(t=np.array([0, 1, 2, 0, 1, 2]) * DT).write(folder / "runs.csv")


def _mixed_labels_parquet(folder: Path):
    ds = _log(N=6).with_columns(trajectory=np.array([1, 1, 1, "b", "b", "b"], dtype=object))
    return (lambda: ds.with_columns(t=np.array([0, 1, 2, 0, 1, 2]) * DT).write(folder / "runs.parquet")), None


# ----------------------------------------------------------------------------- faults
_PLANT_SCRIPT = """
import numpy as np
from mfid import _jit
from mfid.robots.kernel import _cross_motion
out = np.zeros(6); _cross_motion(np.ones(6), np.arange(6.0), out)
print(_jit.cache_dir())
"""


class _Planted:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _jit_env(folder: Path) -> dict:
    unsafe = folder / "unsafe"
    unsafe.mkdir(exist_ok=True)
    os.chmod(unsafe, 0o777)
    (folder / "tmp").mkdir(exist_ok=True)
    return dict(os.environ, NUMBA_CACHE_DIR=str(unsafe), TMPDIR=str(folder / "tmp"), PYTHONPATH=str(ROOT))


def _run_kernel(env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _PLANT_SCRIPT], env=env, capture_output=True, text=True,
                          timeout=CLI_TIMEOUT)


def _planted_cache(folder: Path):
    env = _jit_env(folder)
    _run_kernel(env)  # a legitimate run writes the cache: learn its file names, then plant them
    fallback = folder / "tmp" / f"mfid-numba-{os.getuid()}" / _jit._digest()
    for p in fallback.rglob("*"):
        if p.is_file():
            p.write_bytes(pickle.dumps(_Planted(folder / "PWNED")))
    for p in [fallback.parent, fallback, *(q for q in fallback.rglob("*") if q.is_dir())]:
        os.chmod(p, 0o777)

    def run():
        res = _run_kernel(env)
        if res.returncode != 0:
            raise RuntimeError(res.stderr.strip().splitlines()[-1])
        return res.stdout.strip()

    return run, None


def _no_marker(folder: Path) -> str | None:
    return "planted pickle ran" if (folder / "PWNED").exists() else None


def _damaged_cache(folder: Path):
    env = _jit_env(folder)
    _run_kernel(env)
    for i, p in enumerate(sorted((folder / "tmp" / f"mfid-numba-{os.getuid()}" / _jit._digest()).rglob("*.nb*"))):
        data = p.read_bytes()
        p.write_bytes([data[: len(data) // 2], b"\x80\x05garbage"][i % 2])

    def run():
        res = _run_kernel(env)
        if res.returncode != 0:
            raise RuntimeError(res.stderr.strip().splitlines()[-1])
        return "recompiled"

    return run, None


_WRITER = """
import signal, sys
import numpy as np
from mfid.io import Dataset
from mfid.io.files import install_signal_cleanup
install_signal_cleanup()
signal.signal(signal.SIGINT, signal.default_int_handler)
z = np.random.default_rng(1).standard_normal((300000, 3))
ds = Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(300000) * 1e-3, meta={"version": "new"})
print("ready", flush=True)
ds.write(sys.argv[1])
"""


def _signal_case(sig):
    def make(folder):
        path = Dataset.from_arrays(q=np.ones((10, 1)), qd=np.ones((10, 1)), tau=np.ones((10, 1)),
                                   meta={"version": "old"}).write(folder / "log.csv")

        def run():
            proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path)], env=dict(os.environ, PYTHONPATH=str(ROOT)),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            proc.stdout.readline()
            deadline = time.monotonic() + 60
            while not any(is_temporary(p) and p.name.startswith(".log.csv.") and p.stat().st_size > 0
                          for p in folder.iterdir()) and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.002)
            proc.send_signal(sig)
            proc.communicate(timeout=60)
            return f"exit {proc.returncode}"

        return run, None

    def check(folder):
        ds = read_dataset(folder / "log.csv")
        if ds.meta.get("version") != "old":
            return "old file replaced or lost"
        left = [p.name for p in folder.iterdir() if is_temporary(p)]
        if left and sig != signal.SIGKILL:
            return f"temporary left: {left}"
        return None

    name = {signal.SIGTERM: "SIGTERM", signal.SIGINT: "SIGINT", signal.SIGKILL: "SIGKILL"}[sig]
    promise = "old pair intact" + ("" if sig == signal.SIGKILL else ", no .tmp left")
    return Case("signals", f"{name} during a 300k-row Dataset.write", promise, make, check)


def _overwrite_input(folder: Path):
    data = _csv(folder)
    original = data.read_bytes()
    (folder / "original").write_bytes(original)
    reg = DynamicsInformedRegressor(2, "linear")
    model = DynamicsInformedModel(reg, np.zeros(reg.p))
    return (lambda: model.save(data)), ["identify", str(data), "--method", "rls", "--out", str(data)]


def _umask_save(folder: Path):
    reg = DynamicsInformedRegressor(2, "linear")
    model = DynamicsInformedModel(reg, np.zeros(reg.p))

    def run():
        old = os.umask(0o022)
        try:
            mode = model.save(folder / "m.json").stat().st_mode & 0o777
        finally:
            os.umask(old)
        if mode != 0o644:
            raise RuntimeError(f"mode {mode:o} under umask 022")
        return f"mode {mode:o}"

    return run, None


def _out_folder(folder: Path):
    data = _csv(folder)
    (folder / "models.json").mkdir()
    reg = DynamicsInformedRegressor(2, "linear")
    model = DynamicsInformedModel(reg, np.zeros(reg.p))
    return (lambda: model.save(folder / "models.json")), ["identify", str(data), "--method", "rls", "--out",
                                                          str(folder / "models.json")]


def _input_intact(folder: Path) -> str | None:
    return None if (folder / "log.csv").read_bytes() == (folder / "original").read_bytes() else "input overwritten"


def _units_case(name, **kw):
    def make(folder):
        path = _csv(folder, **kw)
        ds = read_dataset(path)

        def run():
            found = check_units(ds)
            if found:
                raise MfidError("; ".join(map(str, found)))
            return "no finding"

        return run, ["identify", str(path), "--method", "rls", "--out", str(folder / "m.json")]

    return Case("units", name, "error", make, owner="library: handled here; CLI: identify.py/cli.py must call "
                                                      "mfid.io.units_check")


def _physical_model_file(folder: Path, urdf: Path | None = None) -> Path:
    robot = load_robot(str(urdf) if urdf else "planar2")
    names = [f"pi{k}" for k in range(10 * robot.n)] + [f"{b}[{j + 1}]" for b in ("fv", "fc", "offset", "armature")
                                                        for j in range(robot.n)]
    params = np.concatenate([robot.inertial_parameters(), np.zeros(4 * robot.n)])
    return PhysicalModel(robot, params, names, consistent=True).save(folder / "physical.json")


def _cli_case(klass, name, owner, make_args, expected="error"):
    def make(folder):
        return None, make_args(folder)

    return Case(klass, name, expected, make, owner=owner)


def _export_onto_folder(folder: Path) -> list[str]:
    model = _physical_model_file(folder)
    (folder / "out.urdf").mkdir()
    return ["export", str(model), "--format", "urdf", "--out", str(folder / "out.urdf")]


def _export_over_source(folder: Path) -> list[str]:
    urdf = _urdf(folder, lambda t: t)
    model = _physical_model_file(folder, urdf)
    return ["export", str(model), "--format", "urdf", "--out", str(urdf)]


def _constant_log(folder: Path) -> list[str]:
    N = 600
    z = np.zeros((N, 2))
    path = Dataset.from_arrays(q=z + 0.3, qd=z, qdd=z, tau=z + 1.0, t=np.arange(N) * DT).write(folder / "still.csv")
    return ["identify", str(path), "--method", "rls", "--out", str(folder / "m.json")]


def _budget_library(folder: Path):
    return (lambda: check_parameter_budget(parameter_count(30, "linear"), what="rls on 30 joints")), None


def _others() -> list[Case]:
    """Cases whose fix lives in modules this corpus's author does not own (listed with their owner)."""
    return [
        _cli_case("units", "inspect shows the deg/s finding as a warning", "cli.py (_cmd_inspect)",
                  lambda f: _inspect(_csv(f, qd_scale=DEG)), expected="warning"),
        _cli_case("unexcited data", "rls from a log with constant q", "identify.py",
                  _constant_log),
        _cli_case("settings", "negative --eps", "identify.py / estimators",
                  lambda f: ["identify", str(_csv(f)), "--method", "batch", "--eps", "-1",
                             "--out", str(f / "m.json")]),
        Case("resources", "30 joints into RLS (p = 15810): refused before allocation", "error", _budget_library,
             owner="library: handled here; CLI: identify.py must call check_parameter_budget before building "
                   "(not run: would allocate GBs)"),
        _cli_case("output path", "export URDF onto a folder", "export.py", _export_onto_folder),
        _cli_case("output path", "export URDF over its own source URDF", "export.py", _export_over_source),
    ]


def cases() -> list[Case]:
    """The corpus, in table order."""
    return [
        Case("numba cache", "planted code-running pickle at the fallback path (world-writable)",
             "not loaded", _planted_cache, _no_marker),
        Case("numba cache", "truncated / garbage index and data files", "recompiles", _damaged_cache),
        _dataset_case("truncated .csv.gz", _truncated_gz),
        _dataset_case("a 1e300 torque", lambda f: _text(f, "huge.csv", "t,q_1,qd_1,tau_1\n0,0,0,0\n"
                                                                        "0.001,0,0,1e300\n0.002,0,0,0\n")),
        _dataset_case("metadata dt = 0", lambda f: _with_meta(f, {"dt": 0})),
        _dataset_case("metadata dt = -0.001", lambda f: _with_meta(f, {"dt": -0.001})),
        _dataset_case("metadata dt = \"1ms\" (text)", lambda f: _with_meta(f, {"dt": "1ms"})),
        _dataset_case("metadata dt contradicts t (2x)", lambda f: _with_meta(f, {"dt": 2 * DT})),
        _dataset_case("unknown tau_hold", lambda f: _with_meta(f, {"tau_hold": "foh"})),
        _dataset_case("one-row log", lambda f: _text(f, "one.csv", "t,q_1,qd_1,tau_1\n0,0,0,0\n")),
        _dataset_case("flipped byte in a Parquet data page", _flip_parquet),
        _dataset_case("empty run label", lambda f: _text(f, "lab.csv", "t,q_1,qd_1,tau_1,trajectory\n0,0,0,0,a\n"
                                                                       "0.001,0,0,0,\n0.002,0,0,0,a\n")),
        _dataset_case("string run labels (valid)", _labels, expected="ok"),
        _with_check(_dataset_case("run labels \"NA\" and \"None\" (valid, kept as text)",
                                  lambda f: _labels(f, ("NA",) * 3 + ("None",) * 3), expected="ok"),
                    lambda f: None if list(read_dataset(f / "runs.csv").frame["trajectory"]) == ["NA"] * 3 + ["None"] * 3
                    else "labels changed"),
        Case("dataset file", "Parquet write of a label column mixing ints and strings", "error",
             _mixed_labels_parquet),
        _units_case("qd in deg/s, log with t", qd_scale=DEG),
        _units_case("qd in deg/s, log without t", qd_scale=DEG, with_t=False),
        _model_case("n = 5000 in a 3 KB file", lambda d: d.update(n=5000)),
        _model_case("30 joints (p = 15810, 2 GB covariance)", lambda d: (d.update(n=30, joint_names=None),
                                                                         d["regressor"].update(n=30))),
        _model_case("NaN parameter (null)", lambda d: d["parameters"]["G"].__setitem__(0, None)),
        _model_case("unknown kind", lambda d: d.update(kind="magic")),
        _model_case("schema_version as text", lambda d: d.update(schema_version="1")),
        _model_case("parameter block of the wrong size", lambda d: d["parameters"]["M"].pop()),
        _model_case("unknown basis", lambda d: d["regressor"].update(basis="fourier:3")),
        _model_case("coulomb_width = 0", lambda d: d["regressor"].update(coulomb_width=0)),
        Case("output path", "identify X.csv --out X.csv (model over its input)", "input intact, exit 2",
             _overwrite_input, _input_intact),
        Case("output path", "identify --out an existing folder", "error", _out_folder),
        Case("output path", "model file mode under umask 022", "ok", _umask_save),
        _urdf_case("mass=\"abc\"", lambda t: t.replace('<mass value="1.0"/>', '<mass value="abc"/>', 1)),
        _urdf_case("negative mass", lambda t: t.replace('<mass value="1.0"/>', '<mass value="-1"/>', 1)),
        _urdf_case("zero mass with inertia", lambda t: t.replace('<mass value="1.0"/>', '<mass value="0"/>', 1)),
        _urdf_case("inertia not PSD", lambda t: t.replace('ixy="0"', 'ixy="5"', 1)),
        _urdf_case("all links massless", lambda t: re.sub(r"<inertial>.*?</inertial>", "", t)),
        _urdf_case("DOCTYPE with an entity", lambda t: t.replace('<robot name="planar2">',
                                                                 '<!DOCTYPE r [<!ENTITY a "x">]><robot name="&a;">')),
        _urdf_case("negative damping", lambda t: t.replace('damping="3.0"', 'damping="-3"', 1)),
        _signal_case(signal.SIGTERM),
        _signal_case(signal.SIGINT),
        _signal_case(signal.SIGKILL),
        *_others(),
    ]


# ----------------------------------------------------------------------------- running
def _short(text: str, folder: Path, width: int = 110) -> str:
    text = str(text).replace(str(folder) + os.sep, "").replace(str(folder), ".")
    return text if len(text) <= width else text[: width - 3] + "..."


def _library(call, folder: Path) -> tuple[str, bool]:
    start = time.perf_counter()
    try:
        out = call()
    except MfidError as exc:
        return f"{type(exc).__name__} in {time.perf_counter() - start:.3f} s: {_short(exc, folder)}", True
    except Exception as exc:  # an internal failure: not handled
        return f"internal {type(exc).__name__}: {_short(exc, folder)}", False
    return f"ok ({_short(out, folder, 40)})", False


def _cli(args: list[str], folder: Path) -> tuple[str, int, int, float]:
    start = time.monotonic()
    try:
        res = subprocess.run([sys.executable, "-m", "mfid", *args], cwd=folder, capture_output=True, text=True,
                             timeout=CLI_TIMEOUT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    except subprocess.TimeoutExpired:
        return f"timeout after {CLI_TIMEOUT} s", -1, 0, CLI_TIMEOUT
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    return (_short(lines[-1], folder) if lines else ""), res.returncode, len(lines), time.monotonic() - start


def run_case(case: Case, folder: Path, cli: bool = True) -> dict:
    """Run one case in ``folder`` (``cli=False``: the library only); a row of the table as a dict."""
    call, args = case.make(folder)
    if not cli:
        args = None
    lib_got, lib_ok = _library(call, folder) if call is not None else ("-", True)
    if case.expected == "ok":
        lib_ok = lib_got.startswith("ok")
    elif case.expected != "error":  # a promise about the fault, checked on the files
        lib_ok = not lib_got.startswith("internal")
    row = {"class": case.klass, "case": case.name, "expected": case.expected, "library": lib_got,
           "command": "-", "cli": "-", "fix in": case.owner}
    handled = lib_ok
    if args is not None:
        shown, rc, nlines, seconds = _cli(args, folder)
        row["command"] = "mfid " + " ".join(shlex.quote(a if not a.startswith(str(folder)) else
                                                        Path(a).name) for a in args)
        said = f": {shown}" if shown and (call is None or rc != 2) else ""  # else the library column says it
        row["cli"] = f"exit {rc}, {nlines} stderr line(s), {seconds:.1f} s{said}"
        if case.expected == "ok":
            cli_ok = rc == 0
        elif case.expected == "warning":
            cli_ok = rc == 0 and nlines >= 1 and "warning" in shown.lower()
        else:
            cli_ok = rc == 2 and nlines == 1
        handled = handled and cli_ok
    if case.check is not None:
        broken = case.check(folder)
        if broken:
            row["library"] += f" [{broken}]"
            handled = False
    row["handled"] = "yes" if handled else "no"
    return row


def run(only: set[str] | None = None, names: list[str] | None = None) -> list[dict]:
    """Rows for the selected classes (``only``) or case names (``names``); all by default."""
    rows = []
    for case in cases():
        if only and case.klass.split()[0] not in only:
            continue
        if names and case.name not in names:
            continue
        with tempfile.TemporaryDirectory(prefix="mfid-hostile-") as tmp:
            rows.append(run_case(case, Path(tmp)))
        print(f"{rows[-1]['handled']:>3}  {case.klass}: {case.name}", file=sys.stderr, flush=True)
    return rows


def table(rows: list[dict]) -> str:
    header = ["class", "case", "command", "expected", "library", "CLI", "handled", "fix in"]
    body = [[r["class"], r["case"], f"`{r['command']}`".replace("|", "/") if r["command"] != "-" else "-", r["expected"],
             r["library"].replace("|", "/"), r["cli"].replace("|", "/"), r["handled"], r["fix in"]] for r in rows]
    done = sum(r["handled"] == "yes" for r in rows)
    return (f"# Hostile inputs (issue 11)\n\n{done} of {len(rows)} cases handled "
            f"(library raises an MfidError or keeps its promise; the CLI exits 2 with one stderr line).\n"
            f"Produced by `python3 validation/hostile_inputs.py --write`.\n\n" + markdown_table(header, body))


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    parser.add_argument("--only", help="comma list of classes (first word: numba, dataset, units, model, output, "
                                       "URDF, signals)")
    args = parse_args(parser, argv)
    only = set(args.only.split(",")) if args.only else None
    if args.quick and only is None:
        only = {"dataset", "model"}  # the library-side classes: seconds, no CLI processes
    rows = run(only)
    text = table(rows)
    print(text)
    write_result(output_name("hostile_inputs", args.quick), text, args.out)
    return text


if __name__ == "__main__":
    main()
