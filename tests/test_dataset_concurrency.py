"""Dataset files under concurrency and signals (issue 11).

Two writer processes write the same CSV path over and over while this process reads it: every
read sees the data and the sidecar of one and the same write, and a complete file.  A writer
process killed by SIGTERM, SIGINT or SIGKILL in the middle of a large write leaves the old pair
intact; SIGTERM (with ``install_signal_cleanup``) and SIGINT leave no temporary file, SIGKILL may
leave one hidden ``.tmp`` file, which readers ignore.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mfid.io import Dataset, read_dataset, sidecar_path
from mfid.io.files import is_temporary

ROOT = Path(__file__).resolve().parents[1]
ROWS = 400  # rows of each concurrent write (complete files are checked by row count)
WRITES = 40  # writes per writer

WRITER = """
import sys
import numpy as np
from mfid.io import Dataset
path, writer, writes, rows = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
for k in range(writes):
    stamp = 1000.0 * writer + k
    z = np.full((rows, 2), stamp)
    Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(rows) * 1e-3,
                        meta={"writer": writer, "write": k, "dt": 1e-3}).write(path)
"""

BIG_WRITER = """
import signal, sys
import numpy as np
from mfid.io import Dataset
from mfid.io.files import install_signal_cleanup
install_signal_cleanup()
signal.signal(signal.SIGINT, signal.default_int_handler)
rows = int(sys.argv[2])
z = np.random.default_rng(1).standard_normal((rows, 3))
ds = Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(rows) * 1e-3, meta={"version": "new"})
print("ready", flush=True)
ds.write(sys.argv[1])
print("finished", flush=True)
"""


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT))


def test_two_writers_and_a_reader_never_mix_data_and_sidecar(tmp_path):
    path = tmp_path / "shared.csv"
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(w), str(WRITES), str(ROWS)],
                                env=_env(), stderr=subprocess.PIPE, text=True) for w in (1, 2)]
    reads = 0
    try:
        while any(w.poll() is None for w in writers):
            if not path.exists():
                time.sleep(0.001)
                continue
            ds = read_dataset(path)
            stamp = 1000.0 * ds.meta["writer"] + ds.meta["write"]
            assert ds.N == ROWS, "partial file"
            assert np.all(ds.q == stamp), f"data of one write beside the sidecar of another (read {reads})"
            reads += 1
    finally:
        for w in writers:
            w.wait(timeout=120)
    assert [w.returncode for w in writers] == [0, 0], [w.stderr.read() for w in writers]
    assert reads > 10, "the reader never overlapped the writers"
    final = read_dataset(path)
    assert final.meta["write"] == WRITES - 1 and np.all(final.q == 1000.0 * final.meta["writer"] + WRITES - 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shared.csv", "shared.csv.meta.json"]


#: writers started per signal case: on a fast machine the write can end before the signal lands (nothing tested)
SIGNAL_ATTEMPTS = 5


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=["TERM", "INT", "KILL"])
def test_signal_during_a_large_write_keeps_the_old_file(tmp_path, sig):
    path = tmp_path / "log.csv"
    z = np.ones((10, 3))
    Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(10) * 1e-3, meta={"version": "old"}).write(path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for attempt in range(SIGNAL_ATTEMPTS):  # a write that ends before the signal lands tested nothing: again
        if attempt:
            Dataset.from_arrays(q=z, qd=z, tau=z, t=np.arange(10) * 1e-3, meta={"version": "old"}).write(path)
        proc = subprocess.Popen([sys.executable, "-c", BIG_WRITER, str(path), "300000"], env=_env(),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 60
        while not any(is_temporary(p) and p.name.startswith(".log.csv.") and p.stat().st_size > 0
                      for p in tmp_path.iterdir()) and proc.poll() is None:
            assert time.monotonic() < deadline, "the writer wrote no temporary file within 60 s"
            time.sleep(0.002)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
        if "finished" not in out:
            break
    assert "finished" not in out, f"the signal came too late to test anything in {SIGNAL_ATTEMPTS} attempts"
    expected_rc = {signal.SIGTERM: 128 + signal.SIGTERM, signal.SIGINT: -signal.SIGINT, signal.SIGKILL: -signal.SIGKILL}
    assert proc.returncode == expected_rc[sig], err
    left = {p.name: p.read_bytes() for p in tmp_path.iterdir() if not is_temporary(p)}
    assert left == before  # data and sidecar unchanged
    temporaries = [p for p in tmp_path.iterdir() if is_temporary(p)]
    if sig != signal.SIGKILL:
        assert temporaries == []
    ds = read_dataset(path)  # readers never open the leftovers
    assert ds.meta["version"] == "old" and ds.N == 10
    assert sidecar_path(path).is_file()
