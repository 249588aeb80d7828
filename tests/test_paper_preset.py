"""The ``paper`` preset runs the paper's literal mode 1 (eqs. 1-9): every extension off."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_literal_model_stands_through_a_push_below_its_threshold(tmp_path):
    """10 Ns (100 N for 0.1 s) is below the literal model's planted threshold (about 15 Ns
    from behind, ``animtool threshold --push paper``): planted balance holds from the first
    frame to the end. A preset that leaves an extension's bound on (the pelvis's angular
    speed bound, which the paper does not have) failed at the first frame instead."""
    out = tmp_path / "paper"
    r = subprocess.run([sys.executable, "-m", "animtool", "generate", "--push", "paper", "--set", "push.force_N=100",
                        "--set", "clip.duration_s=0.6", "-o", str(out), "--json", "-q"],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["outcome"] == "planted", rep["outcome"]
    assert rep["switch_time_s"] is None
    assert rep["frames"] == 19
