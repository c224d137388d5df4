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
