"""The README's "Command line" block runs as written: every command of its bash block(s), in order, in a fresh
folder, exits 0, and the files it names come out (issue 12: the block validated on a file it never created)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 300  # s per command; the first collect compiles the simulation kernels when their cache is cold


def readme_commands() -> list[str]:
    """The command lines of the bash blocks under README.md's "## Command line" (comments stripped)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Command line", 1)[1].split("\n## ", 1)[0]
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S):
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line:
                lines.append(line)
    return lines


def test_readme_block_is_plain_commands():
    cmds = readme_commands()
    assert len(cmds) >= 8
    for cmd in cmds:
        assert cmd.startswith("mfid "), cmd
        assert "[" not in cmd and "|" not in cmd, f"not runnable as written: {cmd}"


def test_readme_command_block_runs_as_written(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MFID_PROGRESS="0")
    for cmd in readme_commands():
        argv = shlex.split(cmd)
        r = subprocess.run([sys.executable, "-m", "mfid", *argv[1:]], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=TIMEOUT)
        assert r.returncode == 0, f"{cmd}\n{r.stderr}"
        assert "Traceback" not in r.stderr and "Warning:" not in r.stderr, f"{cmd}\n{r.stderr}"
    names = {p.name for p in tmp_path.iterdir()} | {f"figures/{p.name}" for p in (tmp_path / "figures").iterdir()}
    for expected in ("ur5.parquet", "train.parquet", "held_out.parquet", "ur5_model.json", "ur5_rls.json",
                     "ur5_wls.json", "ur5_identified.urdf", "ur5_identified.urdf.friction.json",
                     "figures/signals.png", "figures/torque.png", "figures/plausibility.png"):
        assert expected in names, expected
