"""Clip: time samples of the whole body, with the mode and events of each frame.

Time convention (one place): frame ``i`` is at ``t = i / fps`` [s]; a clip of
``duration_s`` at ``fps`` has ``round(duration_s * fps) + 1`` frames, the first at 0 and
the last at ``duration_s`` (within :data:`animtool.conventions.TIME_TOLERANCE_S`).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .conventions import TIME_TOLERANCE_S


def frame_count(duration_s: float, fps: float) -> int:
    """Frames in a clip of ``duration_s`` at ``fps``, both ends included."""
    return int(round(duration_s * fps + TIME_TOLERANCE_S)) + 1


@dataclass
class Clip:
    """A generated (or read) motion on a rig.

    Attributes:
        rig: the :class:`animtool.rig.Rig` the configurations belong to.
        fps: frames per second [1/s].
        q: (frames, rig.nq) Pinocchio configurations, internal frame [m, rad].
        mode: one string per frame, e.g. ``"planted"``, ``"stepping"``.
        events: dicts with at least ``time_s`` and ``kind`` (push start, switch, ...).
        push: the resolved push spec or None.
        com_m, zmp_m: optional (frames, 3) CoM and ZMP paths from the generator.
        name: a short name (file stem) for exporters.
    """

    rig: Any
    fps: float
    q: np.ndarray
    mode: list[str] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    push: Any = None
    com_m: np.ndarray | None = None
    zmp_m: np.ndarray | None = None
    name: str = "clip"

    @property
    def frames(self) -> int:
        return int(self.q.shape[0])

    @property
    def dt_s(self) -> float:
        return 1.0 / self.fps

    @property
    def times_s(self) -> np.ndarray:
        return np.arange(self.frames) / self.fps

    @property
    def duration_s(self) -> float:
        return (self.frames - 1) / self.fps


def new_file_mode() -> int:
    """The mode a plainly created file gets here (0o666 less the umask): temporary files
    from ``mkstemp`` are 0o600, which would make every output private."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename,
    so a reader (or an interrupted run) never sees a half-written file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
