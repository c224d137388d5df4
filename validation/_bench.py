"""The command line shared by the benchmark scripts (bench_rls.py, bench_mfctc.py).

``--quick`` (smoke test), ``--write`` (only then validation/results/<name>.md is rewritten) and
``--data-dir`` (the shared logs: default ``$MFID_DATA_DIR``, else ``../shared/data`` beside the
repository; a one-line error if a needed file is absent).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mfid.io.files import staged_write

ROOT = Path(__file__).resolve().parents[1]


def data_dir(arg: str | None) -> Path:
    """The folder of the shared logs: ``arg``, else $MFID_DATA_DIR, else ../shared/data beside the repository."""
    return Path(arg or os.environ.get("MFID_DATA_DIR") or ROOT / ".." / "shared" / "data").resolve()


def bench_main(argv, doc: str, name: str, run, needs: str | None = None) -> str:
    """Parse the flags, call ``run(quick, folder)``, print its Markdown and write it with ``--write``.

    needs: a file the benchmark reads from the data folder (checked first), or None."""
    ap = argparse.ArgumentParser(prog=f"{name}.py", description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples and repeats (smoke test)")
    ap.add_argument("--write", action="store_true", help=f"rewrite validation/results/{name}.md")
    ap.add_argument("--data-dir", default=None,
                    help="folder of the shared logs (default $MFID_DATA_DIR or ../shared/data beside the repository)")
    args = ap.parse_args(argv)
    folder = data_dir(args.data_dir)
    if needs is not None and not (folder / needs).is_file():
        sys.exit(f"{name}: {folder / needs} not found; pass --data-dir or set MFID_DATA_DIR")
    text = run(args.quick, folder)
    print(text, end="")
    if args.write:
        with staged_write(ROOT / "validation" / "results" / f"{name}.md") as (tmp,):
            tmp.write_text(text)
    return text
