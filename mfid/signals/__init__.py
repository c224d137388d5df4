"""Signal processing for logs: zero-phase filtering and numerical differentiation."""

from mfid.signals.filters import accelerations, differentiate, lowpass

__all__ = ["lowpass", "differentiate", "accelerations"]
