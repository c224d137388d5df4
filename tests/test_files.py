"""mfid.io.files: staged writes leave nothing behind on failure, follow the umask; JSON is standard."""

import json
import os

import numpy as np
import pytest

from mfid.io.files import json_text, jsonable, staged_write


def test_staged_write_renames_all_in_order(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.csv"
    with staged_write(a, b) as (ta, tb):
        ta.write_text("A")
        tb.write_text("B")
        assert not a.exists() and not b.exists()
    assert a.read_text() == "A" and b.read_text() == "B"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.csv"]


def test_staged_write_failure_keeps_old_file_and_no_temporary(tmp_path):
    a = tmp_path / "a.txt"
    a.write_text("old")
    with pytest.raises(RuntimeError):
        with staged_write(a) as (ta,):
            ta.write_text("half")
            raise RuntimeError("boom")
    assert a.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_staged_write_follows_umask(tmp_path):
    old = os.umask(0o022)
    try:
        with staged_write(tmp_path / "m.json") as (t,):
            t.write_text("{}")
    finally:
        os.umask(old)
    assert (tmp_path / "m.json").stat().st_mode & 0o777 == 0o644


def test_json_is_standard():
    obj = {"a": np.array([1.0, np.nan]), "b": np.float64(np.inf), 3: (np.int64(2),), "s": {2, 1}}
    text = json_text(obj)
    assert json.loads(text) == {"a": [1.0, None], "b": None, "3": [2], "s": [1, 2]}
    assert "NaN" not in text and "Infinity" not in text
    with pytest.raises(TypeError, match="object"):
        jsonable(object())


def test_temporary_names_are_recognised(tmp_path):
    from mfid.io.files import is_temporary, temporary_name

    tmp = temporary_name(tmp_path / "log.csv")
    assert is_temporary(tmp) and tmp.name.startswith(".log.csv.")
    assert not is_temporary(tmp_path / "log.csv") and not is_temporary(tmp_path / ".hidden.tmp")


def test_install_signal_cleanup_turns_sigterm_into_system_exit(tmp_path):
    import signal
    import threading

    from mfid.io.files import install_signal_cleanup

    old = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        assert install_signal_cleanup()
        target = tmp_path / "a.txt"
        with pytest.raises(SystemExit) as info:
            with staged_write(target) as (tmp,):
                tmp.write_text("half")
                os.kill(os.getpid(), signal.SIGTERM)
        assert info.value.code == 128 + signal.SIGTERM
        assert list(tmp_path.iterdir()) == []  # the finally block removed the temporary
        box = []
        worker = threading.Thread(target=lambda: box.append(install_signal_cleanup()))
        worker.start()
        worker.join()
        assert box == [False]  # only the main thread may install handlers
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        assert not install_signal_cleanup()  # a host program's choice is kept
    finally:
        signal.signal(signal.SIGTERM, old)


def test_folder_lock_excludes_writers_while_a_reader_holds_it(tmp_path):
    import threading
    import time

    from mfid.io.files import folder_lock

    events = []

    def write():
        with folder_lock(tmp_path):
            events.append("writer")

    with folder_lock(tmp_path, shared=True):
        writer = threading.Thread(target=write)
        writer.start()
        time.sleep(0.2)
        events.append("reader done")
    writer.join(timeout=5)
    assert events == ["reader done", "writer"]
