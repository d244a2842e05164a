"""The cross-track model of an underactuated AUV (the paper's eq. (1)).

States ``x = [e, psi, v, r]``: cross-track error (m), heading relative to the
path (rad), sway velocity (m/s), yaw rate (rad/s).  Input ``u = [N]``: yaw
moment (N m).  Disturbance ``w`` (eq. (2)): additive on every state equation
(``w1`` sway-velocity current in m/s, ``w2`` in rad/s, ``w3`` sway acceleration
in m/s^2, ``w4`` yaw acceleration in rad/s^2).

    e'   = u_n sin(psi) + v cos(psi)                         + w1
    psi' = r                                                 + w2
    v'   = (d22 v - m11 u_n r) / m22                         + w3
    r'   = ((m11 - m22) u_n v + d33 r + N) / m33             + w4

Presets (see docs/model.md for the provenance of every number):

- ``remus-paper`` -- Table 1 of the paper as printed: ``m33 = m - Z_wdot = 66 kg``
  (a heave added mass used as a yaw inertia, kept because the paper uses it).
- ``remus-prestero`` -- the same, but with the yaw inertia of Prestero's REMUS
  report (2001), ``I_zz - N_rdot = 3.45 + 4.88 = 8.33 kg m^2``.

The input bound is ``|N| <= c u_n^2 delta_max`` with ``c = 6.15`` and
``delta_max`` in radians (15 deg by default): 10.0629 N m at 2.5 m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..validation import as_choice, as_float
from .base import ContinuousModel

__all__ = ["AUVParams", "CrossTrackAUV", "PRESETS", "auv_from_preset"]


@dataclass(frozen=True)
class AUVParams:
    """Physical parameters of the cross-track model.

    Attributes
    ----------
    mass : float
        Rigid-body mass ``m`` (kg).
    X_udot : float
        Surge added mass (kg), negative.
    Y_vdot : float
        Sway added mass (kg), negative.
    yaw_inertia : float
        The coefficient ``m33`` multiplying ``r'`` (kg m^2; the paper's preset uses
        ``m - Z_wdot`` in kg).
    Y_v : float
        Linear sway damping ``d22`` (kg/s), negative.
    N_r : float
        Linear yaw damping ``d33`` (kg m^2/s), negative.
    surge_speed : float
        Constant forward speed ``u_n`` (m/s), > 0.
    rudder_limit_deg : float
        Rudder deflection limit ``delta_max`` (deg), in (0, 90).
    torque_coefficient : float
        ``c`` in ``N_max = c u_n^2 delta_max`` (N s^2 / (m^2 rad)).
    """

    mass: float = 30.5
    X_udot: float = -0.930
    Y_vdot: float = -35.5
    yaw_inertia: float = 66.0
    Y_v: float = -262.0
    N_r: float = -188.0
    surge_speed: float = 2.5
    rudder_limit_deg: float = 15.0
    torque_coefficient: float = 6.15

    def __post_init__(self) -> None:
        for f in fields(self):
            as_float(f.name, getattr(self, f.name))
        if self.surge_speed <= 0:
            raise ConfigError(f"surge_speed must be a number > 0 (m/s), got {self.surge_speed!r}")
        if not 0 < self.rudder_limit_deg < 90:
            raise ConfigError(f"rudder_limit_deg must be a number in (0, 90) deg, got {self.rudder_limit_deg!r}")
        if self.torque_coefficient <= 0:
            raise ConfigError(f"torque_coefficient must be a number > 0, got {self.torque_coefficient!r}")
        if self.m11 <= 0 or self.m22 <= 0:
            raise ConfigError(
                f"mass - X_udot and mass - Y_vdot must be > 0 (kg), got {self.m11!r} and {self.m22!r}"
            )
        if self.yaw_inertia <= 0:
            raise ConfigError(f"yaw_inertia must be a number > 0, got {self.yaw_inertia!r}")

    @property
    def m11(self) -> float:
        """``m - X_udot`` (kg)."""
        return self.mass - self.X_udot

    @property
    def m22(self) -> float:
        """``m - Y_vdot`` (kg)."""
        return self.mass - self.Y_vdot

    @property
    def m33(self) -> float:
        """The yaw inertia coefficient (see :attr:`yaw_inertia`)."""
        return self.yaw_inertia

    @property
    def d22(self) -> float:
        """``Y_v`` (kg/s)."""
        return self.Y_v

    @property
    def d33(self) -> float:
        """``N_r`` (kg m^2/s)."""
        return self.N_r

    @property
    def torque_limit(self) -> float:
        """``N_max = c u_n^2 delta_max`` (N m), ``delta_max`` in radians."""
        return self.torque_coefficient * self.surge_speed**2 * math.radians(self.rudder_limit_deg)


#: Named parameter sets.  ``remus-paper`` is Table 1 of the paper with
#: ``m33 = m - Z_wdot = 30.5 + 35.5``; ``remus-prestero`` uses Prestero (2001)'s
#: yaw inertia ``I_zz - N_rdot = 3.45 + 4.88``.
PRESETS: dict[str, AUVParams] = {
    "remus-paper": AUVParams(),
    "remus-prestero": AUVParams(yaw_inertia=3.45 + 4.88),
}


def auv_from_preset(preset: str = "remus-paper", **overrides: Any) -> "CrossTrackAUV":
    """Build a :class:`CrossTrackAUV` from a preset name with field overrides.

    Parameters
    ----------
    preset : {"remus-paper", "remus-prestero"}
        Base parameter set.
    **overrides
        Any :class:`AUVParams` field, for example ``surge_speed=2.0`` or ``Y_v=-300.0``.
    """
    as_choice("preset", preset, tuple(PRESETS))
    known = {f.name for f in fields(AUVParams)}
    for key in overrides:
        if key not in known:
            raise ConfigError(f"unknown AUV parameter {key!r}; expected one of {', '.join(sorted(known))}")
    return CrossTrackAUV(replace(PRESETS[preset], **overrides))


@dataclass(frozen=True, eq=False)
class CrossTrackAUV(ContinuousModel):
    """The paper's cross-track model with analytic Jacobians.

    Parameters
    ----------
    params : AUVParams
        Physical parameters (default: the ``remus-paper`` preset).
    """

    params: AUVParams = AUVParams()

    state_names = ("e", "psi", "v", "r")
    input_names = ("N",)
    state_units = ("m", "rad", "m/s", "rad/s")
    input_units = ("N m",)
    jacobian_method = "analytic"

    @property
    def u_min(self) -> np.ndarray:
        return np.array([-self.params.torque_limit])

    @property
    def u_max(self) -> np.ndarray:
        return np.array([self.params.torque_limit])

    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Eq. (1) without disturbance; ``x`` ``(..., 4)``, ``u`` ``(..., 1)`` -> ``(..., 4)``."""
        p = self.params
        un = p.surge_speed
        x = np.asarray(x)
        u = np.asarray(u)
        psi, v, r = x[..., 1], x[..., 2], x[..., 3]
        n_in = u[..., 0]
        e_dot = un * np.sin(psi) + v * np.cos(psi)
        v_dot = (p.d22 * v - p.m11 * un * r) / p.m22
        r_dot = ((p.m11 - p.m22) * un * v + p.d33 * r + n_in) / p.m33
        e_dot, r_dot, v_dot, r_b = np.broadcast_arrays(e_dot, r_dot, v_dot, r)
        return np.stack([e_dot, r_b, v_dot, r_dot], axis=-1)

    def jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic ``df/dx`` ``(..., 4, 4)`` and ``df/du`` ``(..., 4, 1)``."""
        p = self.params
        un = p.surge_speed
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        psi, v = x[..., 1], x[..., 2]
        a = np.zeros(batch + (4, 4))
        a[..., 0, 1] = un * np.cos(psi) - v * np.sin(psi)
        a[..., 0, 2] = np.cos(psi)
        a[..., 1, 3] = 1.0
        a[..., 2, 2] = p.d22 / p.m22
        a[..., 2, 3] = -p.m11 * un / p.m22
        a[..., 3, 2] = (p.m11 - p.m22) * un / p.m33
        a[..., 3, 3] = p.d33 / p.m33
        b = np.zeros(batch + (4, 1))
        b[..., 3, 0] = 1.0 / p.m33
        return a, b

    def trim_closed_form(
        self, w: np.ndarray, fixed: dict[int, float]
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Closed-form trim with the cross-track error fixed (``fixed == {0: e0}``).

        Solves ``f(x, u) + w = 0``:  ``r = -w2``,
        ``v = (m11 u_n r - m22 w3) / d22``, ``u_n sin(psi) + v cos(psi) = -w1``
        (the branch with ``|psi| < pi/2``), ``N = (m22 - m11) u_n v - d33 r - m33 w4``.
        Returns ``None`` for other choices of fixed components, or when
        ``|w1| > sqrt(u_n^2 + v^2)`` (no trim exists).
        """
        if set(fixed) != {0}:
            return None
        p = self.params
        un = p.surge_speed
        w = np.asarray(w, dtype=float)
        r = -w[1]
        v = (p.m11 * un * r - p.m22 * w[2]) / p.d22
        radius = math.hypot(un, v)
        if abs(w[0]) > radius:
            return None
        psi = math.asin(-w[0] / radius) - math.atan2(v, un)
        n_trim = (p.m22 - p.m11) * un * v - p.d33 * r - p.m33 * w[3]
        return np.array([fixed[0], psi, v, r]), np.array([n_trim])
