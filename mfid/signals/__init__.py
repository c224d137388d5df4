"""Signal processing for logs: zero-phase filtering, differentiation, decimation, and the
preprocessing of a dataset into identification arrays (:mod:`mfid.signals.preprocess`).  The names
below are imported on first use (:mod:`mfid._lazy`): the filters do not load the dataset type (pandas)."""

from mfid._lazy import lazy_attributes

__all__ = ["lowpass", "differentiate", "accelerations", "decimate", "QDD_CUTOFF_HZ", "prepare", "prepare_rows",
           "decimation_factor", "align_zero_order_hold", "sample_time"]

__getattr__, __dir__ = lazy_attributes(__name__, {
    "filters": ("accelerations", "decimate", "differentiate", "lowpass"),
    "preprocess": ("QDD_CUTOFF_HZ", "align_zero_order_hold", "decimation_factor", "prepare", "prepare_rows",
                   "sample_time"),
})
