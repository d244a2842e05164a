"""Helpers shared by the subcommands: staged output directories and JSON writing."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["staged_output", "write_json", "to_jsonable"]


@contextmanager
def staged_output(out: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary directory; on success move its files into ``out``.

    Nothing appears under ``out`` unless the block finishes without an
    exception, so a failing command never leaves partial results.  Existing
    files of the same name in ``out`` are replaced.
    """
    out_path = Path(out)
    if out_path.exists() and not out_path.is_dir():
        from ..errors import ConfigError

        raise ConfigError(f"--out must be a directory, got the existing file {str(out_path)!r}")
    parent = out_path.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".ltvmpc-", dir=parent))
    except OSError as exc:
        from ..errors import ConfigError

        raise ConfigError(
            f"--out must be a directory that can be created, got {str(out_path)!r} ({exc.strerror or exc})"
        ) from None
    try:
        yield tmp
        out_path.mkdir(parents=True, exist_ok=True)
        for item in sorted(tmp.iterdir()):
            target = out_path / item.name
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(item, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def to_jsonable(value: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats into JSON-safe values (NaN/inf -> null)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON with sorted keys (deterministic bytes)."""
    text = json.dumps(to_jsonable(data), indent=2, sort_keys=True, allow_nan=False)
    Path(path).write_text(text + "\n", encoding="utf-8")
