"""The black-box plant: integrates the true dynamics, exposes only measurements."""

from mfid.plant.plant import GroundTruth, Measurement, Noise, Plant

__all__ = ["Plant", "Measurement", "Noise", "GroundTruth"]
