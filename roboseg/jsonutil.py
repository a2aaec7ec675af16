"""JSON output of library results: one ``default=`` hook for ``json.dump`` used by every writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def json_default(o):
    """NumPy scalars and arrays, paths, enums (``.value``) and objects with ``to_dict()`` as plain JSON types."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "value"):
        return o.value
    if hasattr(o, "to_dict"):
        return o.to_dict()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
