"""The command line shared by the benchmark scripts (bench_rls.py, bench_mfctc.py).

The flags are those of every validation script (:func:`_common.add_output_arguments`): ``--quick``
(smoke test, written as ``<name>_quick.md``), ``--write`` (only then validation/results/<name>.md is
rewritten), ``--out`` and ``--data-dir`` (the shared logs: default ``$MFID_DATA_DIR``, else
``../shared/data`` beside the repository; one line and exit 2 if a needed file is absent).
"""

from __future__ import annotations

import argparse

from _common import add_output_arguments, output_name, parse_args, shared, write_result


def bench_main(argv, doc: str, name: str, run, needs: str | None = None) -> str:
    """Parse the flags, call ``run(quick, folder)``, print its Markdown and write it to the output folder.

    needs: a file the benchmark reads from the data folder (checked first), or None."""
    parser = argparse.ArgumentParser(prog=f"{name}.py", description=doc.splitlines()[0])
    add_output_arguments(parser, data=True)
    args = parse_args(parser, argv)
    folder = shared(needs).parent if needs is not None else None
    text = run(args.quick, folder)
    print(text, end="")
    write_result(output_name(name, args.quick), text, args.out)
    return text
