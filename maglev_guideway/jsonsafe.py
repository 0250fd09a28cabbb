"""JSON-safe copies of results: NaN and infinities become null, numpy scalars Python numbers."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def finite_json(value: Any) -> Any:
    """A copy of ``value`` that ``json.dumps`` writes as strict JSON (recursively)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_json(v) for v in value]
    return value


def write_json_atomically(path: str | Path, value: Any) -> None:
    """Write ``finite_json(value)`` to ``path`` (parents created) through a temporary file and a
    rename, so that a reader never sees half a file."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(target.suffix + ".tmp")
    tmp.write_text(json.dumps(finite_json(value), indent=1))
    tmp.replace(target)
