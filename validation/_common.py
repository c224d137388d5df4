"""Shared helpers of the validation scripts: locating the shared data, writing Markdown tables."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = (ROOT / ".." / "shared" / "data").resolve()
RESULTS = ROOT / "validation" / "results"


def shared(name: str) -> Path:
    """Path of a file in ../shared/data (raises FileNotFoundError with a hint if absent)."""
    path = SHARED_DATA / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: the shared datasets live in ../shared/data beside the project")
    return path


def markdown_table(header: list[str], rows: list[list]) -> str:
    """A GitHub Markdown table; floats in 4 significant digits."""
    def cell(x):
        if isinstance(x, float):
            return f"{x:.4g}"
        return str(x)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(x) for x in row) + " |" for row in rows]
    return "\n".join(lines)


def write_result(name: str, text: str) -> Path:
    """Write validation/results/<name>.md and return its path."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.md"
    path.write_text(text if text.endswith("\n") else text + "\n")
    return path
