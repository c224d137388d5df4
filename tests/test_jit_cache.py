"""mfid._jit: the numba cache folder is private; planted pickles never run; a damaged cache recompiles.

Each test runs a fresh interpreter (the cache folder is chosen at import) with ``NUMBA_CACHE_DIR``
pointing at an unsafe folder (world-writable, not sticky), so mfid falls back to the predictable
``<TMPDIR>/mfid-numba-<uid>/<hash>``; TMPDIR is the test's own folder.
"""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from mfid import _jit

ROOT = Path(__file__).resolve().parents[1]
#: one small kernel, compiled and called; prints the cache folder and the result
SCRIPT = """
import numpy as np
from mfid import _jit
from mfid.robots.kernel import _cross_motion
out = np.zeros(6)
_cross_motion(np.ones(6), np.arange(6.0), out)
print(_jit.cache_dir())
print(out.tolist())
"""
EXPECTED = [2.0, -4.0, 2.0, 1.0, -2.0, 1.0]  # (1,1,1) x (0,1,2) twice: the spatial cross product


class Planted:
    """A pickle that writes a marker file when loaded (what an attacker would plant)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _env(tmp_path):
    unsafe = tmp_path / "unsafe"
    unsafe.mkdir(exist_ok=True)
    os.chmod(unsafe, 0o777)  # world-writable, no sticky bit: never trusted
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(unsafe), TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    return env, tmp / f"mfid-numba-{os.getuid()}" / _jit._digest()


def _run(env):
    res = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    folder, values = res.stdout.strip().splitlines()
    assert eval(values) == EXPECTED
    return Path(folder), res.stderr


def test_trusted_folder_rules(tmp_path):
    uid = os.getuid()
    assert _jit.trusted_folder(tmp_path, ("a", "b"), uid) == tmp_path / "a" / "b"
    assert (tmp_path / "a").stat().st_mode & 0o777 == 0o700
    os.chmod(tmp_path / "a", 0o777)
    assert _jit.trusted_folder(tmp_path, ("a", "b"), uid) is None  # others may write a component
    assert _jit.trusted_folder(tmp_path, ("c",), uid + 1) is None  # owned by someone else
    (tmp_path / "real").mkdir(mode=0o700)
    (tmp_path / "link").symlink_to(tmp_path / "real")
    assert _jit.trusted_folder(tmp_path, ("link",), uid) is None  # symlinks are never followed
    open_dir = tmp_path / "open"
    open_dir.mkdir()
    os.chmod(open_dir, 0o777)
    assert _jit.trusted_folder(open_dir, ("x",), uid) is None  # base writable by others, not sticky
    os.chmod(open_dir, 0o1777)
    assert _jit.trusted_folder(open_dir, ("x",), uid) == open_dir / "x"  # like /tmp


@pytest.mark.parametrize("attack", ["world-writable", "other-owner"])
def test_planted_cache_is_never_loaded(tmp_path, attack):
    env, fallback = _env(tmp_path)
    if attack == "other-owner" and os.getuid() != 0:
        pytest.skip("creating a folder owned by another user needs root")
    # what a legitimate run writes there: learn the index file names, then plant them
    legit, _ = _run(env)
    assert legit == fallback
    names = [p.relative_to(fallback) for p in fallback.rglob("*.nbi")]
    assert names, "the kernel was not cached in the fallback folder"
    marker = tmp_path / "PWNED"
    for p in fallback.rglob("*"):
        if p.is_file():
            p.write_bytes(pickle.dumps(Planted(marker)))
    for p in [fallback.parent, fallback, *(q for q in fallback.rglob("*") if q.is_dir())]:
        if attack == "world-writable":
            os.chmod(p, 0o777)
        else:
            os.chown(p, 4242, 4242)
    used, _ = _run(env)
    assert not marker.exists(), "a planted pickle was unpickled"
    assert used != fallback and fallback not in used.parents
    assert used.stat().st_uid == os.getuid() and used.stat().st_mode & 0o077 == 0


def test_damaged_cache_recompiles(tmp_path):
    env, fallback = _env(tmp_path)
    _run(env)
    files = sorted(p for p in fallback.rglob("*") if p.suffix in (".nbi", ".nbc"))
    assert any(p.suffix == ".nbc" for p in files)
    for i, p in enumerate(files):  # truncated, garbage, empty
        data = p.read_bytes()
        p.write_bytes([data[: len(data) // 2], b"\x80\x05garbage" * 7, b""][i % 3])
    used, stderr = _run(env)
    assert used == fallback
    assert "damaged numba cache" in stderr
    # the entry was rewritten: the next run loads it without any complaint
    _, stderr = _run(env)
    assert "damaged" not in stderr
