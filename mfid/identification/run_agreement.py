"""Do the runs of a multi-run log share one model?  A Chow test of per-run deviations against the pooled fit.

A log whose ``trajectory`` column labels several runs is fitted as one model only if the runs agree;
runs taken with different payloads or tools do not, and one pooled fit would be a compromise that fits
none of them.  For K runs with per-joint normal equations ``A_rj, b_rj, c_rj`` (N_r samples) of the
identifiable columns (the base regressor, or a payload's 10 columns), a *partition* P of the runs into
groups has the model ``theta_r = beta + U u_g(r)``: parameters beta shared by all runs, and a deviation
u_g per group in the directions U (p, s) that can change between runs (the last link's inertial parameters,
where a payload or a tool sits; U = all directions: separate fits per group).  Restricting the deviations
keeps the test from mistaking trajectory-dependent model error (friction a real log's model lacks) for a
change between runs.

1. per-joint noise ``s_j^2 = RSS_j / (sum_r N_r - k / n)`` of the finest partition (every run its own
   deviation, rank k), so a disagreement between runs does not inflate it; floored at ``sigma_floor``
   times the joint's torque RMS (noise-free logs: round-off is no disagreement);
2. rows whitened by ``1 / s_j``; ``s^2`` = the finest partition's whitened RSS / (sum N_r n - k) (about 1;
   taken as at least 1, so a floored ``s_j`` never makes round-off significant);
3. merging two groups into G, against the partition P with G's runs apart (the other groups as they are):
   ``F = ((RSS_G - RSS_P) / d1) / s^2`` with ``d1`` the rank difference, ``d2 = sum N_r n - k``, and the
   *excess* ``e = (RSS_G - RSS_P) / (s^2 sum_G N_r n)`` over G's rows: the extra mean squared residual in
   units of the noise variance (about d1 / (N n) when the runs agree); cumulative over G's runs, so small
   merges do not chain into a large disagreeing group;
4. a merge disagrees when ``p = P(F_{d1,d2} > F) < alpha`` *and* ``e > min_excess``: statistically significant
   and large enough to matter (long real logs make tiny, irrelevant model errors significant);
5. runs are grouped agglomeratively: starting from single runs, the two groups whose merge has the
   smallest excess are merged while the merge does not disagree.  One group: the runs agree.

:func:`check_run_agreement` returns a :class:`RunAgreement` (groups, per-run figures, the test of all
runs pooled against the finest partition); :func:`equations_by_run` and :func:`run_bounds` build its input
from prepared arrays; :func:`enforce_agreement` refuses (or warns about) a log whose runs disagree.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import operator
import warnings

import numpy as np

from mfid.errors import DatasetError, ModelError
from mfid.io.schema import SEGMENT_COLUMN

__all__ = ["RunAgreement", "check_run_agreement", "equations_by_run", "run_bounds", "run_labels",
           "split_bounds", "sum_equations", "disagreement_error", "enforce_agreement", "ALPHA", "MIN_EXCESS", "RANK_RTOL"]

#: significance level of the F test
ALPHA = 1e-3
#: smallest excess (pooled fit's extra mean squared residual / noise variance) counted as a disagreement
MIN_EXCESS = 0.25
#: relative eigenvalue threshold of the column-normalised normal matrix for a run's own-fit rank
RANK_RTOL = 1e-10
#: relative floor of the per-joint noise std (of the joint's torque RMS)
SIGMA_FLOOR = 1e-6


@dataclasses.dataclass
class RunAgreement:
    """Result of :func:`check_run_agreement`.

    labels : (K,) run labels (the ``trajectory`` values, as strings).
    samples : (K,) samples per run (after preprocessing).
    ranks : (K,) rank of each run's own fit.
    groups : lists of run indices (into ``labels``) that agree with each other; largest first.
    pooled_ratio : (K,) RMS of each run's whitened residual under the fit of all runs pooled, over the
        within-run noise (about 1 when the runs agree).
    statistic, p_value, dof, excess : the F test of all runs pooled (dof = (d1, d2)).
    alpha, min_excess : the thresholds used.
    subspace : the directions in which runs were allowed to differ (e.g. "all parameters").
    """

    labels: list
    samples: list
    ranks: list
    groups: list
    pooled_ratio: list
    statistic: float
    p_value: float
    dof: tuple
    excess: float
    alpha: float
    min_excess: float
    subspace: str = "all parameters"

    @property
    def agree(self) -> bool:
        """True when every run is in one group."""
        return len(self.groups) <= 1

    @property
    def disagreeing_runs(self) -> list:
        """Labels of the runs outside the largest group (empty when the runs agree)."""
        return [self.labels[i] for g in self.groups[1:] for i in g]

    def message(self) -> str:
        """One sentence naming the groups of runs and the evidence."""
        def names(g):
            return ("run " if len(g) == 1 else "runs ") + ", ".join(repr(self.labels[i]) for i in g)

        if self.agree:
            return (f"the {len(self.labels)} runs agree (pooled-fit excess {self.excess:.3g} noise variances, "
                    f"p = {self.p_value:.3g})")
        others = "; ".join(names(g) for g in self.groups[1:])
        worst = max(range(len(self.labels)), key=lambda i: self.pooled_ratio[i])
        return (f"the runs disagree: {others} and {names(self.groups[0])} do not fit one model "
                f"(tested: {self.subspace}; F = {self.statistic:.3g}, p = {self.p_value:.2g}; one pooled fit leaves {self.excess:.3g} noise "
                f"variances of extra residual; run {self.labels[worst]!r} residual {self.pooled_ratio[worst]:.3g}x "
                "its own noise): a payload or tool change?")

    def to_dict(self) -> dict:
        """JSON-able dict (as model files record it)."""
        from mfid.io.files import jsonable

        d = dataclasses.asdict(self)
        d["groups"] = [[self.labels[i] for i in g] for g in self.groups]
        d["agree"] = self.agree
        d["disagreeing_runs"] = self.disagreeing_runs
        d["message"] = self.message()
        return jsonable(d)


def run_labels(ds) -> list[str]:
    """Label (string) of each run of the Dataset ``ds`` (``ds.segments()``): the ``trajectory`` value at its first row, with
    ``#k`` appended when a label occurs in several separate runs."""
    segs = ds.segments()
    if SEGMENT_COLUMN not in ds.columns:
        return ["all"] * len(segs)
    col = ds.frame[SEGMENT_COLUMN].to_numpy()
    out, seen = [], {}
    for a, _ in segs:
        s = str(col[a])
        seen[s] = seen.get(s, 0) + 1
        out.append(s if seen[s] == 1 else f"{s}#{seen[s]}")
    return out


def run_bounds(ds, rows) -> list[tuple[int, int]]:
    """Ranges [a, b) of the prepared samples that come from each run of ``ds`` (empty for a run dropped
    in preprocessing).  rows : (N,) increasing dataset row of each prepared sample
    (:func:`mfid.signals.prepare_rows`)."""
    rows = np.asarray(rows)
    starts = np.array([a for a, _ in ds.segments()] + [ds.N])
    idx = np.searchsorted(rows, starts)
    return [(int(idx[k]), int(idx[k + 1])) for k in range(len(starts) - 1)]


def equations_by_run(regressor, q, qd, qdd, tau, bounds) -> list:
    """Per-run per-joint normal equations: for each range (a, b) of ``bounds``,
    ``regressor.joint_normal_equations(q[a:b], qd[a:b], qdd[a:b], tau[a:b])`` (None for an empty range), with
    q, qd, qdd, tau the prepared arrays (N, n) [rad, rad/s, rad/s^2, N m].  Their sum over the
    runs is the whole log's (same regressor evaluations, no extra cost)."""
    return [regressor.joint_normal_equations(q[a:b], qd[a:b], qdd[a:b], tau[a:b]) if b > a else None
            for a, b in bounds]


def split_bounds(bounds, k: int) -> tuple[list, list]:
    """The ranges of ``bounds`` cut at sample k: (pieces, run index of each piece)."""
    pieces, owner = [], []
    for r, (a, b) in enumerate(bounds):
        for lo, hi in ((a, min(b, k)), (max(a, k), b)):
            if hi > lo:
                pieces.append((lo, hi))
                owner.append(r)
    return pieces, owner


def sum_equations(lists) -> list | None:
    """Per-joint sum of several per-joint NormalEquations lists (None entries skipped; None if none left)."""
    lists = [e for e in lists if e is not None]
    if not lists:
        return None
    return [functools.reduce(operator.add, col) for col in zip(*lists)]


def _solve(A, b, rtol=RANK_RTOL):
    """Minimum-norm solution of A x = b on the well-determined eigen-directions of the column-normalised A;
    returns (x, rank)."""
    d = np.diag(A).copy()
    scale = np.where(d > 1e-300, 1.0 / np.sqrt(np.where(d > 1e-300, d, 1.0)), 0.0)
    An = scale[:, None] * A * scale[None, :]
    lam, V = np.linalg.eigh(0.5 * (An + An.T))
    keep = lam > rtol * max(lam[-1], 1e-300)
    y = V[:, keep] @ ((V[:, keep].T @ (scale * b)) / lam[keep])
    return scale * y, int(keep.sum())


def check_run_agreement(run_equations, labels=None, *, subspace=None, subspace_name: str = "all parameters",
                        alpha: float = ALPHA, min_excess: float = MIN_EXCESS,
                        sigma_floor: float = SIGMA_FLOOR) -> RunAgreement:
    """Test whether the runs fit one model (module docstring) and group them.

    Parameters
    ----------
    run_equations : K >= 2 lists (one per run) of per-joint NormalEquations of the same regressor, with
        only identifiable columns (e.g. ``base.restrict_equations`` of each); None entries (runs dropped
        in preprocessing) are left out.
    labels : K run labels (default "1".."K").
    subspace : None (each group of runs may differ in every parameter: separate fits) or U (p, s): the
        directions in which groups may differ, theta_g = beta + U u_g with beta shared (e.g. the base
        directions of the last link's inertial parameters: a payload or tool change).
    subspace_name : what ``subspace`` is, for the report.
    alpha : significance level in (0, 1).  min_excess : >= 0, in noise variances.
    sigma_floor : relative floor of the per-joint noise std.

    Raises ModelError for fewer than two usable runs, mismatched equations, a bad subspace or bad thresholds.
    """
    if not 0 < float(alpha) < 1 or not float(min_excess) >= 0:
        raise ModelError(f"run agreement: alpha must be in (0, 1) and min_excess >= 0, got {alpha!r}, {min_excess!r}")
    labels = [str(i + 1) for i in range(len(run_equations))] if labels is None else [str(s) for s in labels]
    if len(labels) != len(run_equations):
        raise ModelError(f"run agreement: {len(labels)} labels for {len(run_equations)} runs")
    used = [i for i, e in enumerate(run_equations) if e is not None]
    if len(used) < 2:
        raise ModelError(f"run agreement needs at least two runs with data, got {len(used)}")
    eqs = [run_equations[i] for i in used]
    labels = [labels[i] for i in used]
    n, p = len(eqs[0]), eqs[0][0].p
    if any(len(e) != n or any(x.p != p for x in e) for e in eqs):
        raise ModelError("run agreement: every run needs the same joints and parameters")
    U = None if subspace is None else np.asarray(subspace, dtype=float)
    if U is not None and (U.ndim != 2 or U.shape[0] != p or U.shape[1] < 1):
        raise ModelError(f"run agreement: subspace must be a ({p}, s) matrix, got shape {U.shape}")
    A = np.array([[x.A for x in e] for e in eqs])  # (K, n, p, p)
    b = np.array([[x.b for x in e] for e in eqs])  # (K, n, p)
    c = np.array([[x.c for x in e] for e in eqs])  # (K, n)
    N = np.array([e[0].N for e in eqs], dtype=float)  # (K,)
    K = len(eqs)
    finest = [[r] for r in range(K)]
    # 1. per-joint noise from the finest partition (every run its own deviation), unweighted
    thetas, k_fine = _partition_fit(A.sum(1), b.sum(1), finest, U)
    rss_j = c - 2.0 * np.einsum("rji,ri->rj", b, thetas) + np.einsum("ri,rjik,rk->rj", thetas, A, thetas)
    dof_j = max(N.sum() - k_fine / n, 1.0)
    s = np.sqrt(np.maximum(rss_j, 0.0).sum(0) / dof_j)
    s = np.maximum(s, sigma_floor * np.sqrt(c.sum(0) / N.sum()))
    s = np.where(s > 0, s, 1.0)
    w = 1.0 / s**2
    # 2. whitened statistics
    Aw, bw, cw = np.einsum("j,rjik->rik", w, A), np.einsum("j,rji->ri", w, b), c @ w
    rows = N * n

    def fit(partition):
        th, k = _partition_fit(Aw, bw, partition, U)
        rss = np.maximum(cw - 2.0 * np.einsum("ri,ri->r", bw, th) + np.einsum("ri,rik,rk->r", th, Aw, th), 0.0)
        return rss, k

    rss_fine, k_fine = fit(finest)
    d2 = max(float(rows.sum()) - k_fine, 1.0)
    s2 = max(float(rss_fine.sum()) / d2, 1.0)

    def compare(coarse, fine, members):
        """F, p, (d1, d2), excess of the coarser partition against the finer one (rows of ``members``)."""
        (rc, kc), (rf, kf) = coarse, fine
        extra = max(float(rc.sum() - rf.sum()), 0.0)
        d1 = max(kf - kc, 1)
        F = extra / d1 / s2
        return F, _f_sf(F, d1, d2), (d1, d2), extra / s2 / float(rows[members].sum())

    groups = [list(g) for g in finest]
    while len(groups) > 1:
        best = None
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                rest = [g for t, g in enumerate(groups) if t not in (i, j)]
                result = fit(rest + [groups[i] + groups[j]])
                # against the merged runs as singletons: a group's excess is cumulative (no chaining of small merges)
                st = compare(result, fit(rest + [[r] for r in groups[i] + groups[j]]), groups[i] + groups[j])
                if not (st[1] < alpha and st[3] > min_excess) and (best is None or st[3] < best[0]):
                    best = (st[3], i, j, result)
        if best is None:
            break
        _, i, j, _ = best
        groups[i] = sorted(groups[i] + groups[j])
        del groups[j]
    groups.sort(key=lambda g: (-len(g), g[0]))
    pooled = fit([list(range(K))])
    F, pval, dof, excess = compare(pooled, (rss_fine, k_fine), list(range(K)))
    ratio = np.sqrt(pooled[0] / rows / s2)
    ranks = [_solve(Aw[r], bw[r])[1] for r in range(K)]
    return RunAgreement(labels=labels, samples=N.astype(int).tolist(), ranks=ranks, groups=groups,
                        pooled_ratio=ratio.tolist(), statistic=float(F), p_value=float(pval), dof=dof,
                        excess=float(excess), alpha=float(alpha), min_excess=float(min_excess),
                        subspace=subspace_name)


def _partition_fit(A, b, partition, U):
    """Per-run parameters (K, p) of the model theta_r = beta + U u_g(r) (U None: theta_g free per group) fitted
    to per-run normal equations A (K, p, p), b (K, p), and the rank of the fit."""
    K, p = b.shape
    theta = np.empty((K, p))
    if U is None:
        rank = 0
        for g in partition:
            x, k = _solve(A[g].sum(0), b[g].sum(0))
            theta[g] = x
            rank += k
        return theta, rank
    s_ = U.shape[1]
    G = len(partition)
    H = np.zeros((p + G * s_, p + G * s_))
    rhs = np.zeros(p + G * s_)
    H[:p, :p], rhs[:p] = A.sum(0), b.sum(0)
    for t, g in enumerate(partition):
        Ag, bg = A[g].sum(0), b[g].sum(0)
        sl = slice(p + t * s_, p + (t + 1) * s_)
        H[:p, sl] = Ag @ U
        H[sl, :p] = H[:p, sl].T
        H[sl, sl] = U.T @ Ag @ U
        rhs[sl] = U.T @ bg
    x, rank = _solve(H, rhs)
    for t, g in enumerate(partition):
        theta[g] = x[:p] + U @ x[p + t * s_: p + (t + 1) * s_]
    return theta, rank


def _f_sf(F: float, d1: int, d2: float) -> float:
    """Survival function of the F distribution (scipy), 0 for an infinite statistic."""
    import scipy.stats

    return 0.0 if not math.isfinite(F) else float(scipy.stats.f.sf(F, d1, d2))


def disagreement_error(agreement: RunAgreement, what: str) -> DatasetError:
    """The DatasetError of a refused multi-run log: ``what`` (the dataset's name), the ``agreement``'s
    groups (:meth:`RunAgreement.message`), and how to proceed."""
    return DatasetError(f"{what}: {agreement.message()}. Fit the groups separately (split the log by its "
                        "'trajectory' column), identify the payload of each (--method payload), or accept one "
                        "pooled model (--accept-run-disagreement, accept_run_disagreement=True)")


def enforce_agreement(run_equations, labels, accept: bool, what: str, **options) -> RunAgreement | None:
    """:func:`check_run_agreement` of a log's runs, or None for fewer than two runs with data.

    run_equations, labels : as :func:`check_run_agreement`; options : its keyword arguments (subspace, ...).
    accept : fit anyway (a UserWarning names the runs) instead of raising.  what : the log's name in messages.
    Raises :func:`disagreement_error`'s DatasetError when the runs disagree, unless ``accept``."""
    if sum(e is not None for e in run_equations) < 2:
        return None
    agreement = check_run_agreement(run_equations, labels, **options)
    if not agreement.agree:
        if not accept:
            raise disagreement_error(agreement, what)
        warnings.warn(f"{what}: {agreement.message()}; one pooled model fitted as asked", UserWarning, stacklevel=3)
    return agreement
