"""The shared motion-capture clips (``../shared/data/mocap``, CMU walks) for the tests that
need them; those tests skip with the reason where ``../shared`` is absent."""

from pathlib import Path

import pytest

from animtool import paths


def walk_path(stem: str) -> Path:
    """The BVH of the shared walk ``stem`` (e.g. ``cmu_16_15_walk_daz43``), or a skip."""
    shared = paths.shared_dir()
    if shared is None:
        pytest.skip("../shared is absent (set ANIMTOOL_SHARED): real mocap BVH files are not available")
    p = shared / "data" / "mocap" / f"{stem}.bvh"
    if not p.exists():
        pytest.skip(f"{p} is absent")
    return p
