"""The one place where animtool turns data into JSON text (reports, ``--json``, batch summaries).

The output is strict JSON (RFC 8259), readable by every parser: a float that is not finite
(``NaN`` for a quantity that has no value, such as the ZMP of a frame without a central
difference or the ZMP margin of a clip that fell before any contact; ``Infinity`` for a
limit that is off, such as an unbounded joint speed) is written as ``null``. numpy arrays
and scalars become lists and numbers; anything else unknown becomes its ``str``.
"""

from __future__ import annotations

import json
import math
from typing import Any


def to_plain(obj: Any) -> Any:
    """``obj`` with numpy values turned into Python ones and non-finite floats into None."""
    if isinstance(obj, dict):
        return {(k if isinstance(k, str) else str(k)): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency
        return str(obj)
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return to_plain(float(obj))
    return str(obj)


def dumps(obj: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of ``obj`` (non-finite floats as ``null``); raises if any remains."""
    return json.dumps(to_plain(obj), indent=indent, allow_nan=False)


def dumps_line(obj: Any) -> str:
    """:func:`dumps` with a trailing newline, as the files are written."""
    return dumps(obj) + "\n"
