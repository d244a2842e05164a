"""ltvmpc: fast linear time-varying MPC on OSQP for nonlinear systems.

The flagship problem is cross-track control of an underactuated AUV under ocean
currents with a high-gain disturbance observer (see docs/).
"""

from .errors import ConfigError, LtvmpcError, SolverError, StabilityError

__version__ = "0.1.0"

__all__ = ["ConfigError", "LtvmpcError", "SolverError", "StabilityError", "__version__"]
