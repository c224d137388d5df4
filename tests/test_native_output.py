"""mfid._native: what native libraries write on file descriptors 1 and 2 is captured, Python output is not;
the CLI reports captured lines as warnings on stderr, so that ``--json`` prints only standard JSON."""

import json
import os
import sys

import mfid.cli
from mfid._native import MAX_NATIVE_LINES, native_lines, quiet_native_output
from mfid.cli.commands import args_robots
from mfid.cli.output import print_json


def test_native_writes_are_captured_and_python_output_still_shown(capfd):
    with quiet_native_output() as said:
        os.write(1, b"solver banner\n\n")
        os.write(2, b"urdfdom: Error: something\n")
        print("python line")
        print("python error line", file=sys.stderr)
    assert said == ["solver banner", "urdfdom: Error: something"]
    out, err = capfd.readouterr()
    assert out == "python line\n" and err == "python error line\n"


def test_descriptors_are_restored_after_an_exception(capfd):
    try:
        with quiet_native_output():
            raise KeyError("boom")
    except KeyError:
        pass
    os.write(1, b"after\n")
    assert capfd.readouterr().out == "after\n"


def test_native_lines_are_distinct_counted_and_capped():
    lines = native_lines(["a", "b", "a"] + [f"x{k}" for k in range(10)])
    assert lines[0] == "a (2 times)" and lines[1] == "b"
    assert len(lines) == MAX_NATIVE_LINES + 1 and lines[-1] == "... and 7 more distinct lines"


def test_json_output_is_alone_on_stdout_when_a_library_prints(capfd, monkeypatch):
    def noisy(args):
        os.write(1, b"SCS v3.2 - Splitting Conic Solver\n")  # what a C solver prints, bypassing sys.stdout
        print_json({"value": float("nan"), "ok": 1.5})
        return 0

    monkeypatch.setitem(mfid.cli.COMMANDS, "robots", ("noisy", args_robots, noisy))
    assert mfid.cli.main(["robots", "--json"]) == 0
    out, err = capfd.readouterr()
    assert json.loads(out) == {"value": None, "ok": 1.5} and out.count("\n") == 1
    assert err.strip() == "mfid: warning: native library output: SCS v3.2 - Splitting Conic Solver"


def test_library_warnings_of_any_command_are_one_line_each(capfd, monkeypatch):
    import warnings

    def warns(args):
        for _ in range(3):
            warnings.warn("solver said something\n  on two lines", UserWarning)
        print_json({"ok": True})
        return 0

    monkeypatch.setitem(mfid.cli.COMMANDS, "robots", ("warns", args_robots, warns))
    assert mfid.cli.main(["robots", "--json"]) == 0
    out, err = capfd.readouterr()
    assert json.loads(out) == {"ok": True}
    assert err.strip() == "mfid: warning: UserWarning: solver said something on two lines (3 times)"
