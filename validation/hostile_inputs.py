"""Hostile-input corpus (issue 11): generate bad files and faults (validation/_hostile_cases.py and
_hostile_faults.py), run each through the library and through the ``mfid`` command line, and tabulate
what happened.

Every case runs in a fresh temporary folder.  The command line runs in-process through
``mfid.cli.main`` (stdout and stderr captured; what native code writes on the descriptors is captured
by the CLI itself), a few cases through ``python3 -m mfid`` in a fresh interpreter.  A case is
*handled* when:

- the library call raises an :class:`~mfid.errors.MfidError` for a bad input, succeeds for a valid
  one, or keeps its promise under a fault (no planted code run, no file lost, nothing mixed);
- the CLI exits 2 with exactly one stderr line for a bad input; exits 0 for a valid one; exits 0 with
  an ``mfid: warning`` line when a warning is due; exits 0 with exactly one standard JSON object (no
  NaN or Infinity) and nothing else on stdout for ``--json``;
- the files the case protects are intact afterwards;
- it all took less than ``CASE_SECONDS`` and its peak memory stayed under ``CASE_MEGABYTES`` (the
  allocations traced by :mod:`tracemalloc` in this process, numpy's included, and the maximum resident set of
  a ``python3 -m mfid`` child, from ``os.wait4``; the helper processes a fault case starts itself are not
  measured).

    python3 validation/hostile_inputs.py            # print the Markdown table
    python3 validation/hostile_inputs.py --write    # also write validation/results/hostile_inputs.md
    python3 validation/hostile_inputs.py --only units,model   # some classes (first word)
    python3 validation/hostile_inputs.py --quick    # the library-side dataset and model-file classes
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "validation"))

from _common import add_output_arguments, markdown_table, output_name, parse_args, write_result  # noqa: E402
from _hostile_cases import CLASSES, SUBPROCESS_TIMEOUT, Case, file_cases  # noqa: E402
from _hostile_faults import cache_cases, process_cases  # noqa: E402

from mfid.errors import MfidError  # noqa: E402

__all__ = ["Case", "cases", "run_case", "run", "table", "CASE_SECONDS", "CLASSES"]

#: a case (library call, CLI run and checks together) taking longer than this is not handled [s]
CASE_SECONDS = 30.0
#: a case whose peak memory (traced allocations in process, or a CLI child's max RSS) exceeds this is not handled [MB]
CASE_MEGABYTES = 1024.0


def cases() -> list[Case]:
    """The whole corpus in table order: numba-cache faults, file and CLI cases, concurrency and signals."""
    return [*cache_cases(), *file_cases(), *process_cases()]


def _short(text: str, folder: Path, width: int = 110) -> str:
    text = " ".join(str(text).replace(str(folder) + os.sep, "").replace(str(folder), ".").split())
    return text if len(text) <= width else text[: width - 3] + "..."


def _library(call, folder: Path) -> tuple[str, bool]:
    start = time.perf_counter()
    try:
        out = call()
    except MfidError as exc:
        return f"{type(exc).__name__} in {time.perf_counter() - start:.3f} s: {_short(exc, folder)}", True
    except Exception as exc:  # noqa: BLE001 - an internal failure: not handled
        return f"internal {type(exc).__name__}: {_short(exc, folder)}", False
    return f"ok ({_short(out, folder, 40)})", False


def _cli_in_process(args: list[str]) -> tuple[str, str, int]:
    from mfid.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(args)
        except SystemExit as exc:  # argparse's own errors
            rc = exc.code if isinstance(exc.code, int) else 2
    return out.getvalue(), err.getvalue(), rc


def _cli_subprocess(args: list[str], folder: Path) -> tuple[str, str, int, float]:
    """(stdout, stderr, exit code, the child's max resident set [MB]) of ``python3 -m mfid args``."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-m", "mfid", *args], cwd=folder, stdout=out, stderr=err, text=True,
                                env=dict(os.environ, PYTHONPATH=str(ROOT)))
        deadline = time.monotonic() + SUBPROCESS_TIMEOUT
        while True:  # os.wait4 reaps the child with its resource usage (Popen.wait would not give it)
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                proc.kill()
                os.wait4(proc.pid, 0)
                proc.returncode = -9
                return "", f"timeout after {SUBPROCESS_TIMEOUT} s", -1, 0.0
            time.sleep(0.01)
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return out.read(), err.read(), proc.returncode, usage.ru_maxrss / 1024.0  # Linux: ru_maxrss in KiB


def _one_json_object(stdout: str) -> bool:
    def refuse(token):
        raise ValueError(token)

    try:
        return isinstance(json.loads(stdout, parse_constant=refuse), dict)
    except ValueError:
        return False


def _cli_verdict(expected: str, stdout: str, lines: list[str], rc: int) -> bool:
    if expected == "ok":
        return rc == 0
    if expected == "warning":
        return rc == 0 and any(ln.startswith("mfid: warning") for ln in lines)
    if expected == "json":
        return rc == 0 and _one_json_object(stdout)
    return rc == 2 and len(lines) == 1


def run_case(case: Case, folder: Path, cli: bool = True) -> dict:
    """Run one case in ``folder`` (``cli=False``: the library only); a row of the table as a dict."""
    start = time.monotonic()
    tracing = tracemalloc.is_tracing()
    if tracing:
        tracemalloc.reset_peak()
    else:
        tracemalloc.start()
    child_mb = 0.0
    call, args = case.make(folder)
    args = args if cli else None
    lib_got, lib_ok = _library(call, folder) if call is not None else ("-", True)
    if case.expected in ("ok", "json"):
        lib_ok = lib_got.startswith("ok") or call is None
    elif case.expected != "error":  # a warning due, or a promise about the fault (checked on the files)
        lib_ok = not lib_got.startswith("internal")
    row = {"class": case.klass, "case": case.name, "expected": case.expected, "library": lib_got,
           "command": "-", "cli": "-"}
    handled = lib_ok
    if args is not None:
        t0 = time.monotonic()
        if case.subprocess:
            stdout, stderr, rc, child_mb = _cli_subprocess(args, folder)
        else:
            stdout, stderr, rc = _cli_in_process(args)
        seconds = time.monotonic() - t0
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        row["command"] = "mfid " + " ".join(shlex.quote(a if not a.startswith(str(folder)) else
                                                        os.path.relpath(a, folder)) for a in args)
        shown = _short(lines[-1], folder) if lines else ""
        said = f": {shown}" if shown and (call is None or rc != 2) else ""  # else the library column says it
        how = "subprocess" if case.subprocess else "in-process"
        row["cli"] = f"exit {rc}, {len(lines)} stderr line(s), {seconds:.1f} s {how}{said}"
        handled = handled and _cli_verdict(case.expected, stdout, lines, rc)
    if case.check is not None:
        broken = case.check(folder)
        if broken:
            row["library"] += f" [{broken}]"
            handled = False
    seconds = time.monotonic() - start
    traced_mb = tracemalloc.get_traced_memory()[1] / 2**20
    if not tracing:
        tracemalloc.stop()
    if seconds > CASE_SECONDS:
        row["library"] += f" [took {seconds:.0f} s]"
        handled = False
    row["memory"] = f"{traced_mb:.1f} traced" + (f", child {child_mb:.0f} RSS" if child_mb else "")
    if max(traced_mb, child_mb) > CASE_MEGABYTES:
        row["library"] += f" [peak {max(traced_mb, child_mb):.0f} MB]"
        handled = False
    row["seconds"] = seconds
    row["handled"] = "yes" if handled else "no"
    return row


def _run_in_temporary_folder(case: Case) -> dict:
    with tempfile.TemporaryDirectory(prefix="mfid-hostile-") as tmp:
        try:
            return run_case(case, Path(tmp))
        finally:
            for p in Path(tmp).rglob("*"):  # read-only folders made by a case
                if p.is_dir():
                    os.chmod(p, 0o755)


def run(only: set[str] | None = None, names: list[str] | None = None) -> list[dict]:
    """Rows for the selected classes (``only``: first words) or case names (``names``); all by default."""
    rows = []
    for case in cases():
        if only and case.klass.split()[0] not in only:
            continue
        if names and case.name not in names:
            continue
        rows.append(_run_in_temporary_folder(case))
        print(f"{rows[-1]['handled']:>3}  {rows[-1]['seconds']:5.1f} s  {case.klass}: {case.name}", file=sys.stderr,
              flush=True)
    return rows


def table(rows: list[dict]) -> str:
    """The Markdown report: a per-class summary (tried, handled) and one row per case."""
    classes: dict[str, list[int]] = {}
    for r in rows:
        counts = classes.setdefault(r["class"], [0, 0])
        counts[0] += 1
        counts[1] += r["handled"] == "yes"
    done = sum(r["handled"] == "yes" for r in rows)
    total_s = sum(r.get("seconds", 0.0) for r in rows)
    summary = markdown_table(["class", "tried", "handled"], [[k, a, b] for k, (a, b) in classes.items()])
    header = ["class", "case", "command", "expected", "library", "CLI", "peak memory [MB]", "handled"]
    body = [[r["class"], r["case"], f"`{r['command']}`".replace("|", "/") if r["command"] != "-" else "-",
             r["expected"], r["library"].replace("|", "/"), r["cli"].replace("|", "/"), r.get("memory", "-"),
             r["handled"]] for r in rows]
    peak = max((float(r.get("memory", "0").split()[0]) for r in rows), default=0.0)
    return (f"# Hostile inputs (issue 11)\n\n{done} of {len(rows)} cases handled in {total_s:.0f} s (library: an "
            "MfidError for bad input, success for valid input, the promise kept under a fault; CLI: exit 2 with one "
            "stderr line, exit 0 for valid input, a warning line where due, only standard JSON on stdout with "
            f"--json; protected files intact; under {CASE_SECONDS:.0f} s and {CASE_MEGABYTES:.0f} MB per case; the "
            f"largest traced peak was {peak:.0f} MB).  Produced by "
            "`python3 validation/hostile_inputs.py --write`; the same corpus runs in the suite "
            "(tests/test_hostile_inputs.py; the numba-cache, signal and two-writer faults through "
            "tests/test_jit_cache.py and tests/test_dataset_concurrency.py).\n\n" + summary + "\n\n" + markdown_table(header, body))


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser)
    parser.add_argument("--only", help=f"comma list of classes (first word: {', '.join(CLASSES)})")
    args = parse_args(parser, argv)
    only = set(args.only.split(",")) if args.only else None
    if args.quick and only is None:
        only = {"dataset", "model"}
    text = table(run(only))
    print(text)
    write_result(output_name("hostile_inputs", args.quick), text, args.out)
    return text


if __name__ == "__main__":
    main()
