"""Where shipped data lives: ``rigs/``, ``presets/`` beside the package (the checkout)."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
"""The project folder (the clone) holding rigs/, presets/ and exporters/."""


def rigs_dir() -> Path:
    return Path(os.environ.get("ANIMTOOL_RIGS", ROOT / "rigs"))


def presets_dir() -> Path:
    return Path(os.environ.get("ANIMTOOL_PRESETS", ROOT / "presets"))


def shared_dir() -> Path | None:
    """``../shared`` beside the clone (CI puts a copy there), or None when absent."""
    env = os.environ.get("ANIMTOOL_SHARED")
    p = Path(env) if env else ROOT.parent / "shared"
    return p if p.is_dir() else None
