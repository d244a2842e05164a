"""Disturbance observers: the interface, ``none``, ``known`` and the high-gain observer.

- :mod:`.base` -- the :class:`Observer` protocol and the trivial observers.
- :mod:`.config` -- :class:`ObserverConfig` (the ``[observer]`` scenario table).
- :mod:`.hgo` -- the sampled high-gain observer (pure update functions + class).
- :mod:`.analysis` -- transfer functions, norms and the eps trade-off (python-control).
- :mod:`.factory` -- :func:`build_observer`.
- :mod:`.plots` -- figures (matplotlib).

``analyse_observer`` and ``ObserverReport`` are loaded on first use: python-control
takes about a second to import and the simulator does not need it.
"""

from __future__ import annotations

from typing import Any

from .base import KnownDisturbance, NoObserver, Observer
from .config import ObserverConfig, euler_dt_limit
from .factory import build_observer
from .hgo import HighGainObserver, SampledGains, hgo_update, sampled_gains

__all__ = [
    "HighGainObserver",
    "KnownDisturbance",
    "NoObserver",
    "Observer",
    "ObserverConfig",
    "ObserverReport",
    "SampledGains",
    "analyse_observer",
    "build_observer",
    "euler_dt_limit",
    "hgo_update",
    "sampled_gains",
]

_LAZY = {"analyse_observer", "ObserverReport"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from . import analysis

        return getattr(analysis, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
