"""Signal processing for logs: zero-phase filtering, differentiation, decimation, and the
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

__all__ = ["lowpass", "differentiate", "accelerations", "decimate", "QDD_CUTOFF_HZ", "prepare", "prepare_rows",
           "decimation_factor", "align_zero_order_hold", "sample_time"]
