"""Running the CLI as users do (a subprocess) and checking its one-line errors."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def animtool(*args, cwd=None, env=None, timeout=300):
    """``python -m animtool ARGS`` with this checkout importable and NO_COLOR set."""
    e = dict(os.environ, NO_COLOR="1", PYTHONPATH=str(ROOT))
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "animtool", *args], capture_output=True, text=True, cwd=cwd,
                          env=e, timeout=timeout)


def assert_one_line_error(r, *needles, code=2):
    """Exit ``code``, one line ``animtool: error: ...`` on stderr holding every needle, no traceback."""
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    err = r.stderr.strip()
    assert "Traceback" not in r.stderr
    assert len(err.splitlines()) == 1, err
    assert err.startswith("animtool: error: "), err
    for n in needles:
        assert n in err, err
