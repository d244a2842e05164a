"""Models: the protocol (:mod:`.base`) and the paper's AUV (:mod:`.auv`)."""

from .auv import PRESETS, AUVParams, CrossTrackAUV, auv_from_preset
from .base import ContinuousModel, FunctionModel, numeric_jacobians

__all__ = [
    "AUVParams",
    "ContinuousModel",
    "CrossTrackAUV",
    "FunctionModel",
    "PRESETS",
    "auv_from_preset",
    "numeric_jacobians",
]
