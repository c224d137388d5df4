"""The held-out workflow and the checks of the `mfid` command line (issue 12, items 2-6), run in-process through
``mfid.cli.main`` on a small noise-free planar2 log (two runs, t restarting in each).

- mfid split / identify --train-fraction / validate --held-out cut the same rows (mfid.split.split_dataset);
- options that do not apply are one-line errors with exit 2; argparse's own errors too; --help shows defaults;
- validate's verdict (text and --json), export's plausibility refusal, progress on stderr, --plot PNGs,
  files written with the umask.
"""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

import mfid
from mfid.cli import KINEMATICS_FREE_OPTIONS, PHYSICAL_OPTIONS, build_parser, main
from mfid.split import split_dataset

DT = 2e-3
RUN_SAMPLES = 600  # per run: 1.2 s


def _trajectory(robot, phase: float):
    t = np.arange(RUN_SAMPLES) * DT
    w = 2 * np.pi * np.array([0.7, 1.3])
    a = np.array([[0.9], [0.7]])
    q = (a * np.sin(w[:, None] * t[None] + phase)).T + 0.2 * np.sin(3.1 * t[:, None] + phase)
    qd = (a * w[:, None] * np.cos(w[:, None] * t[None] + phase)).T + 0.2 * 3.1 * np.cos(3.1 * t[:, None] + phase)
    qdd = (-a * w[:, None] ** 2 * np.sin(w[:, None] * t[None] + phase)).T - 0.2 * 3.1**2 * np.sin(3.1 * t[:, None] + phase)
    return t, q, qd, qdd, robot.inverse_dynamics(q, qd, qdd)


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """planar2, two runs labelled "a" and "b", noise-free, with qdd; written as Parquet."""
    robot = mfid.load_robot("planar2")
    parts = [_trajectory(robot, p) for p in (0.0, 1.1)]
    t, q, qd, qdd, tau = (np.concatenate([p[i] for p in parts]) for i in range(5))
    ds = mfid.Dataset.from_arrays(q, qd, tau, t=t, qdd=qdd, extra={"trajectory": ["a"] * RUN_SAMPLES + ["b"] * RUN_SAMPLES},
                                  meta={"robot": "planar2", "source": "simulated"})
    path = tmp_path_factory.mktemp("log") / "log.parquet"
    ds.write(path)
    return path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_split_is_per_run_and_the_same_rows_as_identify_and_validate(log, tmp_path, capsys):
    ds = mfid.read_dataset(log)
    train, test = split_dataset(ds, train_fraction=0.75)
    assert train.N == 2 * 450 and test.N == 2 * 150
    assert list(train.frame["trajectory"].unique()) == ["a", "b"] == list(test.frame["trajectory"].unique())
    code, out, _ = run(capsys, "split", log, "--train-fraction", 0.75, "--out-train", tmp_path / "tr.parquet",
                       "--out-test", tmp_path / "te.csv")
    assert code == 0 and "450" not in out and "900 samples" in out
    np.testing.assert_array_equal(mfid.read_dataset(tmp_path / "te.csv").q, test.q)
    code, out, _ = run(capsys, "identify", log, "--robot", "planar2", "--train-fraction", 0.75, "--prior-weight", 0,
                       "--out", tmp_path / "m.json", "--json")
    info = json.loads(out)
    assert code == 0 and info["method"] == "physical" and info["samples"] <= train.N  # the default with --robot
    assert info["split"] == {"train_fraction": 0.75, "per": "run"}
    a = run(capsys, "validate", tmp_path / "m.json", log, "--held-out", "--json")
    b = run(capsys, "validate", tmp_path / "m.json", tmp_path / "te.csv", "--json")
    va, vb = json.loads(a[1]), json.loads(b[1])
    assert va["samples"] == vb["samples"] and np.allclose(va["torque_rmse"], vb["torque_rmse"], rtol=1e-12, atol=0)
    assert max(va["torque_nrmse"]) < 1e-4  # noise-free, exact model class


def test_time_window_keeps_the_pieces_around_it_as_runs(log):
    ds = mfid.read_dataset(log)
    train, test = split_dataset(ds, time_window="0.4:0.8")
    assert train.N == 2 * 200 and test.N == 2 * 400
    assert list(test.frame["trajectory"].unique()) == ["a/before", "a/after", "b/before", "b/after"]
    with pytest.raises(mfid.DatasetError, match="leaves the training part empty"):
        split_dataset(ds, time_window="5:6")


@pytest.mark.parametrize("argv, match", [
    (["--friction", "viscous"], "--friction does not apply to --method rls"),
    (["--robot", "planar2", "--method", "rls"], "--robot does not apply to --method rls"),
    (["--prior-weight", "0"], "--prior-weight does not apply to --method rls"),
    (["--mass-ratio", "0.5:2"], "--mass-ratio does not apply"),
    (["--com-bounds", "none"], "--com-bounds does not apply"),
    (["--robot", "planar2", "--basis", "trig:2"], "--basis does not apply to --method physical"),
    (["--robot", "planar2", "--memory", "2"], "--memory does not apply"),
    (["--robot", "planar2", "--coulomb"], "--coulomb does not apply"),
    (["--robot", "planar2", "--no-damping"], "--no-damping does not apply"),
    (["--robot", "planar2", "--eps", "1e-3"], "--eps does not apply"),
    (["--method", "wls", "--robot", "planar2", "--prior-weight", "0"], "--prior-weight applies only to --method physical"),
    (["--method", "batch", "--forgetting", "0.99"], "--forgetting applies only to --method rls"),
    (["--qdd-cutoff", "5"], "--qdd-cutoff: .* has qdd columns"),
    (["--train-fraction", "1.5"], "argument --train-fraction: expected a number in \\(0, 1\\)"),
    (["--train-fraction", "0.5", "--time-window", "0:1"], "not allowed with argument"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_options_that_do_not_apply_are_one_line_errors(log, tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["identify", str(log), "--out", str(tmp_path / "m.json"), *argv]))
    _, err = capsys.readouterr()
    assert exc.value.code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(match, err), err
    assert not (tmp_path / "m.json").exists()


def test_every_option_shows_its_default_in_help():
    for command in ("identify", "validate", "collect", "split", "inspect", "export"):
        parser = build_parser(command)
        sub = next(a for a in parser._actions if hasattr(a, "choices") and isinstance(a.choices, dict)).choices[command]
        for action in sub._actions:
            if not action.option_strings or action.dest == "help" or action.required:
                continue
            assert "default" in sub.formatter_class(prog="x")._get_help_string(action), (command, action.dest)
    assert set(KINEMATICS_FREE_OPTIONS).isdisjoint(PHYSICAL_OPTIONS)


def test_method_default_is_said_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["identify", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "default: physical with --robot, else rls" in out


def test_validate_verdict_plausibility_plots_progress_and_umask(log, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MFID_PROGRESS", "1")
    old = os.umask(0o022)
    try:
        code, out, err = run(capsys, "identify", log, "--robot", "planar2", "--train-fraction", 0.75,
                             "--out", tmp_path / "m.json")
        assert code == 0 and "plausibility against the URDF" in out and "prior weight" in out
        assert "mfid: fit (physical" in err and "done" in err  # progress forced on
        assert stat.S_IMODE(os.stat(tmp_path / "m.json").st_mode) == 0o644
        code, out, err = run(capsys, "validate", tmp_path / "m.json", log, "--held-out", "--robot", "planar2",
                             "--plot", tmp_path / "fig")
        assert code == 0 and "verdict: no problem found" in out and "mfid: score" in err
        assert "M positive definite at 100.0 %" in out and "solver of the fit" in out
        from matplotlib.image import imread

        for name in ("torque", "residuals", "mass_matrix_eigenvalues", "plausibility"):
            img = imread(tmp_path / "fig" / f"{name}.png")
            assert img.shape[0] > 200 and img.shape[1] > 400 and np.std(img[..., :3]) > 0.02, name
            assert stat.S_IMODE(os.stat(tmp_path / "fig" / f"{name}.png").st_mode) == 0o644
        code, out, _ = run(capsys, "export", tmp_path / "m.json", "--format", "urdf", "--out", tmp_path / "x.urdf")
        assert code == 0
        for f in ("x.urdf", "x.urdf.friction.json"):
            assert stat.S_IMODE(os.stat(tmp_path / f).st_mode) == 0o644
    finally:
        os.umask(old)
    code, out, err = run(capsys, "validate", tmp_path / "m.json", log, "--held-out", "--json")
    assert code == 0 and err == ""  # --json: no progress
    verdict = json.loads(out)["verdict"]
    assert verdict["ok"] and verdict["worse_than_zero"] == [] and verdict["M_positive_definite_fraction"] == 1.0
    assert verdict["plausibility"]["plausible"] and verdict["solver_status"] == "optimal"


def test_verdict_flags_a_bad_model_and_export_refuses_it(log, tmp_path, capsys):
    code, _, _ = run(capsys, "identify", log, "--robot", "planar2", "--out", tmp_path / "m.json")
    doc = json.loads((tmp_path / "m.json").read_text())
    model = mfid.load_model(tmp_path / "m.json")
    p = model.parameters.copy()
    p[0:10] *= 10.0  # link 1 ten times heavier: still consistent, not plausible
    bad = mfid.models.PhysicalModel(model.robot, p, model.parameter_names, robot_spec={"name": "planar2"},
                                    consistent=True, info=doc["training"])
    bad.save(tmp_path / "bad.json")
    code, out, _ = run(capsys, "validate", tmp_path / "bad.json", log, "--json")
    v = json.loads(out)["verdict"]
    assert code == 0 and not v["ok"] and v["worse_than_zero"] == [1]  # link 1 drives joint 1 only
    assert any("link 1" in f and "10x the URDF" in f for f in v["plausibility"]["flags"])
    code, _, err = run(capsys, "export", tmp_path / "bad.json", "--format", "json", "--out", tmp_path / "bad.doc.json")
    assert code == 2 and "implausible" in err and "link 1" in err and "--force" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "bad.doc.json").exists()
    code, _, _ = run(capsys, "export", tmp_path / "bad.json", "--format", "json", "--out", tmp_path / "bad.doc.json",
                     "--force")
    assert code == 0


def test_inspect_and_collect_plots(log, tmp_path, capsys):
    from matplotlib.image import imread

    code, out, _ = run(capsys, "inspect", log, "--plot", tmp_path / "i")
    assert code == 0 and "units       no suspicion" in out
    code, out, _ = run(capsys, "collect", "--robot", "planar2", "--duration", 0.5, "--out", tmp_path / "c.parquet",
                       "--plot", tmp_path / "c")
    assert code == 0
    for path in (tmp_path / "i" / "signals.png", tmp_path / "i" / "ranges.png", tmp_path / "c" / "tracking.png"):
        img = imread(path)
        assert img.shape[0] > 200 and np.std(img[..., :3]) > 0.02, path


def test_library_warnings_become_one_mfid_line(capsys):
    import warnings

    from mfid.cli.output import one_line_warnings as _one_line_warnings

    with _one_line_warnings():
        for _ in range(3):
            warnings.warn("Solution may be inaccurate.\nTry another solver", UserWarning)
        np.log(np.zeros(1))
    err = capsys.readouterr().err.splitlines()
    assert err == ["mfid: warning: UserWarning: Solution may be inaccurate. Try another solver (3 times)",
                   "mfid: warning: RuntimeWarning: divide by zero encountered in log"]
