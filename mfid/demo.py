"""`mfid demo`: the pipeline on the built-in planar2 arm, end to end, with a printed summary."""

from __future__ import annotations

from pathlib import Path

from mfid.collect import collect, format_collect_summary

__all__ = ["run_demo"]


def run_demo(out_dir="mfid-demo", seed: int = 0, duration: float = 20.0) -> dict:
    """Collect an excitation log on planar2, write it to out_dir, and return a summary dict
    (key "text" holds the printable report)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ds, summary = collect("planar2", "excite", duration=duration, seed=seed)
    path = ds.write(out / "planar2_excite.parquet")
    summary["out"] = str(path)
    lines = ["mfid demo: planar2 (the paper's 2-link arm)", "", "1. collect", format_collect_summary(summary)]
    return {"collect": summary, "text": "\n".join(lines)}
