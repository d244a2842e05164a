"""Writing run results: the trajectory CSV, the summary JSON and version stamps."""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .simulation import SimResult

__all__ = ["write_trajectory_csv", "trajectory_columns", "versions"]


def trajectory_columns(result: SimResult) -> list[str]:
    """``t``, the states, the inputs and ``w1_hat..wn_hat`` (the CSV header)."""
    n = len(result.state_names)
    return ["t", *result.state_names, *result.input_names, *[f"w{i + 1}_hat" for i in range(n)]]


def write_trajectory_csv(result: SimResult, path: str | Path) -> None:
    """One row per controller sample; numbers with 12 significant digits (deterministic)."""
    table = np.column_stack([result.t, result.x, result.u, result.w_hat])
    lines = [",".join(trajectory_columns(result))]
    lines.extend(",".join(f"{v:.12g}" for v in row) for row in table)
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def versions() -> dict[str, Any]:
    """Versions of Python, ltvmpc and its numerical dependencies, and the machine."""
    out: dict[str, Any] = {"python": platform.python_version(), "machine": platform.machine()}
    for dist in ("ltvmpc", "numpy", "scipy", "control", "osqp", "qpsolvers", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out
