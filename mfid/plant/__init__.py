"""The black-box plant: integrates the true dynamics, exposes only measurements.  The names below are
imported on first use (:mod:`mfid._lazy`)."""

from mfid._lazy import lazy_attributes

__all__ = ["Plant", "Measurement", "Noise", "GroundTruth"]

__getattr__, __dir__ = lazy_attributes(__name__, {"plant": ("GroundTruth", "Measurement", "Noise", "Plant")})
