"""Many logs through the command line (mfid.cli.streamed): identify / validate over files, globs and
directories equal the library's streamed fit; bad input (another arm, a corrupt file) exits 2 with one line
naming the file and a dead worker exits 1 with one line, and no model file is written; collect --seeds writes
one file per seed; a dask.distributed LocalCluster of 2 worker processes (loopback) gives the serial fit."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

import mfid
import mfid.signals
import mfid.streaming.fit as streaming_fit
from mfid.cli import main
from mfid.streaming import identify_streamed, validate_streamed
from _streaming_bench import bench


#: the CLI runs the library's streamed fit: the same statistics, merged in the same order
SAME_RTOL = 1e-12
#: another executor merges the same per-file statistics in the same (file) order
EXECUTOR_RTOL = 1e-14


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    robot = mfid.load_robot("planar2")
    folder = tmp_path_factory.mktemp("runs")
    return robot, bench.write_logs(robot, folder, 3, 1500)


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _wls(*inputs, out, extra=()):
    return ["identify", *inputs, "--robot", "planar2", "--method", "wls", "--out", out, *extra]


def test_identify_over_a_directory_on_two_workers_equals_the_library(logs, tmp_path, capsys, monkeypatch):
    robot, paths = logs
    monkeypatch.setenv("MFID_PROGRESS", "1")
    out = tmp_path / "m.json"
    code, stdout, stderr = _cli(capsys, *_wls(paths[0].parent, out=out, extra=("--workers", 2, "--chunk-rows", 500)))
    assert code == 0, stderr
    progress = [line for line in stderr.splitlines() if line.startswith("mfid: statistics")]
    assert progress[-1].startswith("mfid: statistics 3/3 files,") and "samples/s" in progress[-1]
    assert "streamed over 3 files" in stdout
    got = mfid.load_model(out)
    ref = identify_streamed(paths, "wls", robot=robot)
    assert bench.relative(got.parameters, ref.parameters) < SAME_RTOL
    assert got.info["streaming"]["workers"] == 2 and got.info["streaming"]["chunk_rows"] == 500


def test_validate_takes_a_glob_and_a_file(logs, tmp_path, capsys):
    robot, paths = logs
    model = identify_streamed(paths[:2], "wls", robot=robot).save(tmp_path / "m.json")
    code, stdout, stderr = _cli(capsys, "validate", model, str(paths[0].parent / "run000[01].parquet"), paths[2],
                                "--json")
    assert code == 0, stderr
    got, ref = json.loads(stdout), validate_streamed(model, paths)
    assert got["files"] == [str(p) for p in paths] and got["samples"] == ref["samples"]
    np.testing.assert_allclose(got["rmse"], ref["rmse"], rtol=SAME_RTOL)


def test_options_of_one_file_are_refused_for_many(logs, tmp_path, capsys):
    _, paths = logs
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in _wls(*paths, out=tmp_path / "m.json", extra=("--train-fraction", "0.7"))])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--train-fraction does not apply to several files" in err
    code, _, err = _cli(capsys, "identify", *paths, "--out", tmp_path / "m.json")  # default method rls
    assert code == 2 and "rls is sequential" in err and not (tmp_path / "m.json").exists()


def test_another_joint_count_exits_2_naming_the_file(logs, tmp_path, capsys):
    _, paths = logs
    bad = bench.synthetic_log(mfid.load_robot("ur5"), 1500, 7).write(tmp_path / "ur5.parquet")
    out = tmp_path / "m.json"
    code, _, err = _cli(capsys, *_wls(*paths, bad, out=out, extra=("--workers", 2)))
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "ur5.parquet: 6 joints, but the first file has 2" in err
    assert not out.exists()


def test_corrupt_file_among_many_exits_2_naming_it(logs, tmp_path, capsys):
    _, paths = logs
    bad = tmp_path / "broken.parquet"
    bad.write_bytes(b"PAR1 this is not a parquet file")
    out = tmp_path / "m.json"
    code, _, err = _cli(capsys, *_wls(paths[0], bad, paths[1], out=out, extra=("--workers", 2)))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "broken.parquet" in err
    assert not out.exists()


def _kill_own_process(task):
    os.kill(os.getpid(), signal.SIGKILL)


def test_killed_worker_exits_1_with_one_line_and_no_model(logs, tmp_path, capsys, monkeypatch):
    _, paths = logs
    monkeypatch.setattr(streaming_fit, "file_statistics", _kill_own_process)  # forked workers inherit it
    out = tmp_path / "m.json"
    code, _, err = _cli(capsys, *_wls(*paths, out=out, extra=("--workers", 2)))
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and "worker process died while processing" in err
    assert not out.exists()


def test_collect_seeds_writes_one_file_per_seed(tmp_path, capsys):
    code, stdout, err = _cli(capsys, "collect", "--robot", "planar2", "--duration", "0.3", "--seeds", "3:6",
                             "--workers", "2", "--out", tmp_path / "run{seed:02d}.csv", "--json")
    assert code == 0, err
    files = json.loads(stdout)["files"]
    assert [Path(f).name for f in files] == ["run03.csv", "run04.csv", "run05.csv"]
    assert [mfid.read_dataset(f).meta["seed"] for f in files] == [3, 4, 5]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"run0{s}.csv" for s in (3, 4, 5)] + [f"run0{s}.csv.meta.json" for s in (3, 4, 5)])
    with pytest.raises(SystemExit) as exc:
        main(["collect", "--workers", "2", "--out", str(tmp_path / "one.parquet")])
    assert exc.value.code == 2 and "--workers applies only with --seeds" in capsys.readouterr().err


def test_dask_local_cluster_of_two_worker_processes(logs, tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    robot, paths = logs
    serial = identify_streamed(paths, "wls", robot=robot)
    out = tmp_path / "m.json"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        got = identify_streamed(paths, "wls", robot=robot, client=client)
        code, _, err = _cli(capsys, *_wls(*paths, out=out, extra=("--scheduler", cluster.scheduler_address)))
    assert code == 0, err
    assert bench.relative(got.parameters, serial.parameters) < EXECUTOR_RTOL
    assert bench.relative(mfid.load_model(out).parameters, serial.parameters) < EXECUTOR_RTOL
    assert got.info["streaming"]["executor"] == "DaskExecutor"
    assert all(os.getpid() != int(w.rsplit(":", 1)[1]) for w in got.info["streaming"]["worker_cpu_s"])


def test_progress_lines_are_bounded_and_report_throughput():
    """Long fits: on a pipe at most PROGRESS_LINES lines per pass (every k-th file and the last), each with files
    done / total and samples per second; a terminal redraws one line in place; --json / --quiet switch it off."""
    import io

    from mfid.cli.streamed import PROGRESS_LINES, StreamProgress
    from mfid.streaming import Progress

    out = io.StringIO()
    show = StreamProgress(True, out)
    for k in range(1, 101):
        show(Progress("statistics", k, 100, 1000 * k, 0.5 * k))
    lines = out.getvalue().splitlines()
    assert len(lines) == PROGRESS_LINES
    assert lines[-1] == "mfid: statistics 100/100 files, 100000 samples, 2e+03 samples/s, 50.0 s"
    tty = io.StringIO()
    tty.isatty = lambda: True
    live = StreamProgress(True, tty)
    for k in (1, 2):
        live(Progress("count", k, 2, 10 * k, 1.0))
    assert tty.getvalue() == "\rmfid: count 1/2 files, 10 samples, 10 samples/s, 1.0 s\rmfid: count 2/2 files, 20 samples, 20 samples/s, 1.0 s\n"
    quiet = io.StringIO()
    StreamProgress(False, quiet)(Progress("count", 1, 1, 1, 1.0))
    assert quiet.getvalue() == ""


def test_progress_on_worker_processes_counts_every_file(logs):
    from mfid.streaming import ProcessExecutor

    _, paths = logs
    seen = []
    with_pool = ProcessExecutor(2)
    try:
        identify_streamed(paths, "ols", robot="planar2", executor=with_pool, progress=seen.append)
    finally:
        with_pool.close()
    assert [p.files_done for p in seen] == list(range(1, len(paths) + 1))
    assert seen[-1].samples_done == sum(mfid.signals.prepare(mfid.read_dataset(p))[0].shape[0] for p in paths)
    assert seen[-1].samples_per_s == pytest.approx(seen[-1].samples_done / seen[-1].elapsed_s)
