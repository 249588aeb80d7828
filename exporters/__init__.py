"""Output formats, found through the ``animtool.exporters`` entry point group.

An exporter is an object with ``name`` (e.g. ``"bvh"``), ``extensions`` (e.g.
``(".bvh",)``) and ``write(clip, path, names=None)``. Installed packages register
exporter classes under the entry point group :data:`ENTRY_POINT_GROUP` (this project's
``pyproject.toml`` registers :class:`exporters.bvh.BvhExporter` and
:class:`exporters.usd.UsdExporter`); the built-in exporters
are always available too, so a plain checkout that is not pip-installed works.
"""

from __future__ import annotations

import warnings
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from animtool.errors import OutputError

ENTRY_POINT_GROUP = "animtool.exporters"


@runtime_checkable
class Exporter(Protocol):
    """What the CLI needs from an output format."""

    name: str
    extensions: tuple[str, ...]

    def write(self, clip: Any, path: str | Path, names: dict[str, str] | None = None) -> None:
        """Write ``clip`` to ``path`` atomically; ``names`` maps rig segment -> output joint name."""
        ...


def _builtin_exporters() -> list[Any]:
    """The formats this package ships (also registered as entry points when installed)."""
    from .bvh import BvhExporter
    from .usd import UsdExporter

    return [BvhExporter(), UsdExporter()]


def available_exporters() -> dict[str, Exporter]:
    """Exporters by name, sorted: those registered as entry points, plus the built-ins.

    An entry point that fails to load, or does not look like an exporter, is skipped
    with a :class:`RuntimeWarning` naming it. A registered exporter with a built-in's
    name replaces the built-in.
    """
    found: dict[str, Exporter] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            obj = ep.load()
            if isinstance(obj, type):
                obj = obj()
        except Exception as e:  # noqa: BLE001 - a broken plugin must not break the tool
            warnings.warn(f"exporter entry point {ep.name!r} ({ep.value}) failed to load: {e}",
                          RuntimeWarning, stacklevel=2)
            continue
        if not (isinstance(getattr(obj, "name", None), str) and callable(getattr(obj, "write", None))
                and isinstance(getattr(obj, "extensions", None), (tuple, list))):
            warnings.warn(f"exporter entry point {ep.name!r} ({ep.value}) is not an exporter "
                          f"(needs name, extensions and write)", RuntimeWarning, stacklevel=2)
            continue
        found[obj.name] = obj
    for obj in _builtin_exporters():
        found.setdefault(obj.name, obj)
    return dict(sorted(found.items()))


def known_extensions() -> list[str]:
    """Every extension some exporter writes, e.g. ``['.bvh']``."""
    return sorted({e.lower() for ex in available_exporters().values() for e in ex.extensions})


def exporter_for_suffix(suffix: str) -> Exporter:
    """The exporter for a file extension (``".bvh"``, ``"bvh"``, any case).

    Raises :class:`animtool.errors.OutputError` listing the known extensions.
    """
    s = str(suffix).strip().lower()
    if s and not s.startswith("."):
        s = "." + s
    exporters = available_exporters()
    for ex in exporters.values():
        if s in (e.lower() for e in ex.extensions):
            return ex
    known = sorted({e.lower() for ex in exporters.values() for e in ex.extensions})
    what = f"unknown output format {s!r}" if s else "the output has no file extension"
    raise OutputError(f"{what}; known extensions: {', '.join(known)}")


def checked_clip_q(clip: Any):
    """The clip's configurations as a (frames, rig.nq) float array, after the checks every
    exporter needs (shape, at least one frame, finite values, fps > 0); ``OutputError``
    otherwise."""
    import math

    import numpy as np

    rig = clip.rig
    q = np.asarray(clip.q, dtype=float)
    where = f"clip {getattr(clip, 'name', '?')!r}"
    if q.ndim != 2 or q.shape[1] != rig.nq:
        raise OutputError(f"{where}: q must be (frames, {rig.nq}), got shape {q.shape}")
    if q.shape[0] < 1:
        raise OutputError(f"{where} has no frames")
    bad = np.flatnonzero(~np.isfinite(q).all(axis=1))
    if bad.size:
        raise OutputError(f"{where}: frame {int(bad[0])} has non-finite values")
    fps = float(clip.fps)
    if not (math.isfinite(fps) and fps > 0):
        raise OutputError(f"{where}: fps must be > 0, got {clip.fps!r}")
    return q

