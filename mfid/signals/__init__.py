"""Signal processing for logs: zero-phase filtering, differentiation, decimation, unit checks."""

from mfid.signals.filters import accelerations, decimate, differentiate, lowpass
from mfid.signals.units import UnitIssue, check_units, raise_on_unit_issues

__all__ = ["lowpass", "differentiate", "accelerations", "decimate", "UnitIssue", "check_units",
           "raise_on_unit_issues"]
