"""Human-readable text for the CLI's summaries (printing only; the numbers come from the API)."""

from __future__ import annotations

__all__ = ["format_identify_summary", "fmt_vector"]


def fmt_vector(v, digits: int = 3) -> str:
    """[a, b, c] with `digits` significant digits."""
    return "[" + ", ".join(f"{x:.{digits}g}" for x in v) + "]"


def format_identify_summary(s: dict) -> str:
    """Lines for `mfid identify`."""
    lines = [f"identified a {s.get('kind', '')} model by {s['method']}"
             + (f" (basis {s['basis']})" if s.get("basis") else "")
             + f" from {s['samples']} samples"]
    lines.append(f"  parameters {s['parameters']}, regressor rank {s['rank']}, condition number "
                 f"{s['condition_number']:.3g}")
    for d in s.get("dropped_blocks", []):
        lines.append(f"  dropped block {d['block']}: {d['reason']}")
    lines.append(f"  training torque RMSE per joint [N m]: {fmt_vector(s['training_rmse'])}")
    if "apriori_rmse" in s:
        lines.append(f"  RLS a-priori RMSE per joint [N m]:     {fmt_vector(s['apriori_rmse'])}  "
                     f"(lam {s['lam']:.6g}, updated on {100 * s['update_fraction']:.1f} % of samples)")
    if "constraint_margins" in s:
        margins = ", ".join(f"{k}: {v:.3g}" for k, v in s["constraint_margins"].items())
        lines.append(f"  constraint margins (min eigenvalue - eps): {margins}; solver {s['solver']} ({s['status']})")
        lines.append(f"  min eigenvalue of M over training states: {s['min_eig_M_training']:.3g}")
    lines.append(f"  qdd: {s['qdd']}")
    if "out" in s:
        lines.append(f"  wrote {s['out']}")
    return "\n".join(lines)
