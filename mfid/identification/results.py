"""Typed diagnostics of an identification: :class:`FitInfo` (status + diagnostics + ``to_dict()``, after
qpsolvers' ``Solution``).

A model file stores ``model.info`` as a flat JSON object (file contract); ``FitInfo.to_dict()`` writes
that object and ``FitInfo.from_dict()`` reads it back, so the text formatters and ``--json`` read typed
fields instead of string keys.  Keys the dataclasses do not know are kept in ``extra``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["FitInfo", "Preprocessing", "RLSDiagnostics", "BatchDiagnostics", "PhysicalDiagnostics"]


class _Flat:
    """Helpers of the flat-dict blocks below: ``_from(d)`` picks this block's keys from a flat dict."""

    #: fields written only when not None
    _optional: tuple[str, ...] = ()

    @classmethod
    def _keys(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def _from(cls, d: dict):
        return cls(**{k: d[k] for k in cls._keys() if k in d})

    def _items(self) -> dict:
        return {k: getattr(self, k) for k in self._keys()
                if not (k in self._optional and getattr(self, k) is None)}


@dataclass
class Preprocessing(_Flat):
    """How the log became (q, qd, qdd, tau) (:func:`mfid.signals.prepare_rows`'s notes).

    Parameters
    ----------
    qdd : how qdd was obtained.
    trimmed_samples : samples dropped at run edges (filter transients, zero-order-hold alignment).
    decimation : the parallel filtering and decimation applied, or None.
    trajectories : number of runs, when a ``trajectory`` column labels several.
    trajectories_dropped_too_short : runs too short to filter.
    tau : the torque alignment applied, or None.
    """

    qdd: str | None = None
    trimmed_samples: int | None = None
    decimation: str | None = None
    trajectories: int | None = None
    trajectories_dropped_too_short: int | None = None
    tau: str | None = None
    _optional = ("decimation", "trajectories", "trajectories_dropped_too_short", "tau")


@dataclass
class RLSDiagnostics(_Flat):
    """Recursive least squares replayed over the log.

    Parameters
    ----------
    lam : forgetting factor.
    memory_s : memory dt / (1 - lam) [s] (None without a sample time or for lam = 1).
    recall_threshold : adaptive-recall threshold [N^2 m^2] or None.
    update_fraction : fraction of samples that updated the estimate.
    apriori_rmse : per-joint RMS of the one-step-ahead (a-priori) error [N m].
    apriori_rmse_after_warmup : the same after the first 10 % of the log [N m].
    covariance_bounded_steps : updates where the covariance floor acted.
    floor_every : the RLS floor policy: None, the floor period K, or "auto".
    """

    lam: float | None = None
    memory_s: float | None = None
    recall_threshold: float | None = None
    update_fraction: float | None = None
    apriori_rmse: list | None = None
    apriori_rmse_after_warmup: list | None = None
    covariance_bounded_steps: int | None = None
    floor_every: int | str | None = None


@dataclass
class BatchDiagnostics(_Flat):
    """Constrained batch fit (cvxpy) with cutting planes on M(q) >= eps I.

    Parameters
    ----------
    solver, status : the conic solver used and its status.
    solve_time_s : solver time [s].
    constraint_states : states where M(q) >= eps I is imposed.
    cutting_plane_rounds : rounds of the cutting-plane loop.
    eps : the margin [kg m^2].
    mass_matrix_guarantee : where M >= eps I is guaranteed.
    constraint_margins : LMI name -> min eigenvalue - eps.
    min_eig_M_training : smallest eigenvalue of M over the checked training states [kg m^2].
    equality_residual : residual of the equality constraints (batch-free-c).
    unexcited_directions : parameter directions the data do not excite (batch).
    """

    solver: str | None = None
    status: str | None = None
    solve_time_s: float | None = None
    constraint_states: int | None = None
    cutting_plane_rounds: int | None = None
    eps: float | None = None
    mass_matrix_guarantee: str | None = None
    constraint_margins: dict | None = None
    min_eig_M_training: float | None = None
    equality_residual: float | None = None
    unexcited_directions: int | None = None
    _optional = ("unexcited_directions",)


@dataclass
class PhysicalDiagnostics(_Flat):
    """Physical fit with the robot's kinematics (:func:`mfid.identification.physical.identify_physical`).

    Parameters
    ----------
    robot : the robot's name.
    friction : friction terms of the model.
    condition_number_normalized : condition number of the column-normalized base regressor.
    residual_rms : per-joint residual RMS [N m].
    noise_sigma : per-joint noise estimate [N m].
    unmodelled_terms : friction terms of the robot this model has no column for.
    solver, status, solve_time_s : the LMI fit's solver, status and time [s] (``physical`` only).
    prior_weight : weight of the log-det prior, or None.
    min_pseudo_inertia_eigenvalue : smallest pseudo-inertia eigenvalue over the links.
    """

    robot: str | None = None
    friction: list | None = None
    condition_number_normalized: float | None = None
    residual_rms: list | None = None
    noise_sigma: list | None = None
    unmodelled_terms: list | None = None
    solver: str | None = None
    status: str | None = None
    solve_time_s: float | None = None
    prior_weight: float | None = None
    min_pseudo_inertia_eigenvalue: float | None = None
    _optional = ("solver", "status", "solve_time_s", "prior_weight", "min_pseudo_inertia_eigenvalue")


_COMMON = ("method", "samples", "parameters", "rank", "condition_number", "training_rmse", "fit_time_s", "basis",
           "dropped_blocks", "dataset", "dataset_meta")
_BLOCKS = {"rls": RLSDiagnostics, "batch": BatchDiagnostics, "physical": PhysicalDiagnostics}
_BLOCK_OF_METHOD = {"rls": "rls", "batch": "batch", "batch-free-c": "batch", "ols": "physical", "wls": "physical",
                    "physical": "physical", "iv": "physical", "didim": "physical"}


@dataclass
class FitInfo:
    """Diagnostics of one identification.

    Parameters
    ----------
    method : the method's name (``mfid.identification.METHODS``).
    samples : samples fitted.
    parameters : parameters p of the model.
    rank : numerical rank of the (base) regressor.
    condition_number : its condition number.
    training_rmse : per-joint torque RMSE on the training samples [N m].
    fit_time_s : fit time [s].
    preprocessing : :class:`Preprocessing`.
    basis : the basis (kinematics-free methods).
    dropped_blocks : regressor blocks dropped as collinear, [{"block", "reason"}].
    dataset : the training file, if any.
    dataset_meta : robot, source, controller, seed of the training log.
    rls, batch, physical : the method's own diagnostics (one of them is set).
    extra : keys of the flat dict this class does not know (kept as they are).
    """

    method: str
    samples: int
    parameters: int
    rank: int
    condition_number: float
    training_rmse: list | None = None
    fit_time_s: float | None = None
    preprocessing: Preprocessing = field(default_factory=Preprocessing)
    basis: str | None = None
    dropped_blocks: list | None = None
    dataset: str | None = None
    dataset_meta: dict | None = None
    rls: RLSDiagnostics | None = None
    batch: BatchDiagnostics | None = None
    physical: PhysicalDiagnostics | None = None
    extra: dict = field(default_factory=dict)

    @property
    def status(self) -> str:
        """The solver's status for solver-based fits, else ``"solved"`` (closed-form fits)."""
        block = self.batch or self.physical
        return (block.status if block is not None else None) or "solved"

    @property
    def diagnostics(self):
        """The method's own diagnostics block (RLS, batch or physical), or None."""
        return self.rls or self.batch or self.physical

    def to_dict(self) -> dict[str, Any]:
        """The flat dict stored as ``model.info`` in model files (and printed by ``--json``)."""
        out = {k: getattr(self, k) for k in _COMMON
               if getattr(self, k) is not None or k in ("dataset", "training_rmse")}
        out.update(self.preprocessing._items())
        for name in _BLOCKS:
            block = getattr(self, name)
            if block is not None:
                out.update(block._items())
        out.update(self.extra)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> FitInfo:
        """Read a flat ``model.info`` dict back (unknown keys go to ``extra``).

        Parameters
        ----------
        d : the dict, as :meth:`to_dict` writes it.
        """
        block = _BLOCK_OF_METHOD.get(d.get("method"))
        kwargs = {k: d.get(k) for k in _COMMON}
        kwargs["preprocessing"] = Preprocessing._from(d)
        known = set(_COMMON) | set(Preprocessing._keys())
        if block is not None:
            kwargs[block] = _BLOCKS[block]._from(d)
            known |= set(_BLOCKS[block]._keys())
        kwargs["extra"] = {k: v for k, v in d.items() if k not in known}
        return cls(**kwargs)
