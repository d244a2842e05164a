"""The finite-horizon optimal control problem both MPC controllers solve.

For a sample ``x0`` and an input sequence ``U = (u_0, ..., u_{N-1})`` the
prediction is the discrete RK4 map with the disturbance estimate in the model,

    x_{i+1} = F_d(x_i, u_i; w_hat),     i = 0..N-1,

and the cost (eq. (14) with the index ranges of eq. (19), see docs/theory.md)

    J(U) = sum_{i=1}^{N}   (x_i - x_s)' Q (x_i - x_s)
         + sum_{i=0}^{N-1} (u_i - u_s)' R (u_i - u_s)
         + rho sum_{i=0}^{N-1} (u_i - u_{i-1})' (u_i - u_{i-1})     (u_{-1} = u_prev)
         + (x_N - x_s)' P (x_N - x_s)                               (P = 0 without a terminal cost)

subject to ``u_min <= u_i <= u_max``.  LTV-MPC minimises a local quadratic model
of ``J``; NMPC minimises ``J`` itself; both are scored with :meth:`OCP.cost`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .integrators import rk4_jacobians, rk4_step
from .models.base import ContinuousModel

__all__ = ["OCP"]


@dataclass(frozen=True, eq=False)
class OCP:
    """One instance of the MPC problem.

    Attributes
    ----------
    model : ContinuousModel
        Prediction model.
    horizon : int
        ``N``.
    dt : float
        Sample time (s).
    substeps : int
        RK4 substeps per sample.
    Q : numpy.ndarray
        ``(n, n)`` state weight.
    R : numpy.ndarray
        ``(m, m)`` input weight.
    P : numpy.ndarray
        ``(n, n)`` terminal weight (zeros for none).
    x_ref : numpy.ndarray
        ``(n,)`` state target ``x_s``.
    u_ref : numpy.ndarray
        ``(m,)`` input target ``u_s``.
    w : numpy.ndarray
        ``(n,)`` disturbance in the prediction model.
    rate_weight : float
        ``rho``.
    u_prev : numpy.ndarray
        ``(m,)`` last applied input (only used when ``rate_weight > 0``).
    """

    model: ContinuousModel
    horizon: int
    dt: float
    substeps: int
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    w: np.ndarray
    rate_weight: float = 0.0
    u_prev: np.ndarray | None = None

    @property
    def lower(self) -> np.ndarray:
        """``(N, m)`` lower input bounds."""
        return np.broadcast_to(self.model.u_min, (self.horizon, self.model.n_u))

    @property
    def upper(self) -> np.ndarray:
        """``(N, m)`` upper input bounds."""
        return np.broadcast_to(self.model.u_max, (self.horizon, self.model.n_u))

    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Predicted states ``(N + 1, n)`` (row 0 is ``x0``) for inputs ``U`` ``(N, m)``."""
        X = np.empty((self.horizon + 1, self.model.n_x))
        X[0] = x0
        for i in range(self.horizon):
            X[i + 1] = rk4_step(self.model, X[i], U[i], self.w, self.dt, self.substeps)
        return X

    def stage_cost(self, x: np.ndarray, u: np.ndarray) -> float:
        """``g(x, u) = (x - x_s)' Q (x - x_s) + (u - u_s)' R (u - u_s)`` (Theorem 1's g)."""
        dx = np.asarray(x) - self.x_ref
        du = np.asarray(u) - self.u_ref
        return float(dx @ self.Q @ dx + du @ self.R @ du)

    def cost(self, x0: np.ndarray, U: np.ndarray) -> float:
        """``J(U)`` for the start ``x0`` ``(n,)`` and inputs ``U`` ``(N, m)``."""
        U = np.asarray(U, dtype=float).reshape(self.horizon, self.model.n_u)
        return self._cost_from(self.rollout(x0, U), U)

    def _cost_from(self, X: np.ndarray, U: np.ndarray) -> float:
        dx = X[1:] - self.x_ref
        du = U - self.u_ref
        total = np.einsum("ij,jk,ik->", dx, self.Q, dx) + np.einsum("ij,jk,ik->", du, self.R, du)
        total += dx[-1] @ self.P @ dx[-1]
        if self.rate_weight > 0.0:
            prev = np.zeros(self.model.n_u) if self.u_prev is None else self.u_prev
            dU = np.diff(np.vstack([prev, U]), axis=0)
            total += self.rate_weight * float(np.sum(dU * dU))
        return float(total)

    def cost_and_gradient(self, x0: np.ndarray, U: np.ndarray) -> tuple[float, np.ndarray]:
        """``J(U)`` and ``dJ/dU`` (shape ``(N, m)``) by the adjoint of the RK4 map.

        The adjoint recursion uses the exact Jacobians of the discrete map
        (:func:`~ltvmpc.integrators.rk4_jacobians`), so the gradient is exact
        to rounding for the discrete problem.
        """
        U = np.asarray(U, dtype=float).reshape(self.horizon, self.model.n_u)
        N = self.horizon
        X = np.empty((N + 1, self.model.n_x))
        X[0] = x0
        A = np.empty((N, self.model.n_x, self.model.n_x))
        B = np.empty((N, self.model.n_x, self.model.n_u))
        for i in range(N):
            X[i + 1], A[i], B[i] = rk4_jacobians(self.model, X[i], U[i], self.w, self.dt, self.substeps)
        J = self._cost_from(X, U)
        dx = X[1:] - self.x_ref
        grad = 2.0 * (U - self.u_ref) @ self.R.T
        if self.rate_weight > 0.0:
            prev = np.zeros(self.model.n_u) if self.u_prev is None else self.u_prev
            dU = np.diff(np.vstack([prev, U]), axis=0)
            grad += 2.0 * self.rate_weight * dU
            grad[:-1] -= 2.0 * self.rate_weight * dU[1:]
        lam = 2.0 * (self.Q + self.P) @ dx[-1]  # dJ/dx_N
        for i in range(N - 1, -1, -1):
            grad[i] += B[i].T @ lam  # x_{i+1} depends on u_i
            if i > 0:
                lam = 2.0 * self.Q @ dx[i - 1] + A[i].T @ lam
        return J, grad
