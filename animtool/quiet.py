"""Keep C libraries' banners off stdout (stdout carries data: ``--json``)."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def silence_stdout():
    """Point file descriptor 1 at /dev/null at the OS level for the duration (qpOASES prints
    its licence banner with printf when a solver instance is first created)."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        try:
            sys.stdout.flush()
        except Exception:  # noqa: BLE001
            pass
        os.dup2(saved, fd)
        os.close(saved)
