"""Signal processing for logs: zero-phase filtering, differentiation, decimation, unit checks, and the
preprocessing of a dataset into identification arrays (:mod:`mfid.signals.preprocess`)."""

from mfid.signals.filters import accelerations, decimate, differentiate, lowpass
from mfid.signals.preprocess import (
    QDD_CUTOFF_HZ,
    align_zero_order_hold,
    decimation_factor,
    prepare,
    prepare_rows,
    sample_time,
)
from mfid.signals.units import UnitIssue, check_units, raise_on_unit_issues

__all__ = ["lowpass", "differentiate", "accelerations", "decimate", "UnitIssue", "check_units",
           "raise_on_unit_issues", "QDD_CUTOFF_HZ", "prepare", "prepare_rows", "decimation_factor",
           "align_zero_order_hold", "sample_time"]
