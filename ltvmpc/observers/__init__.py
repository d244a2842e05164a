"""Disturbance observers: the interface, ``none``, ``known`` and the high-gain observer."""

from .base import KnownDisturbance, NoObserver, Observer

__all__ = ["KnownDisturbance", "NoObserver", "Observer"]
