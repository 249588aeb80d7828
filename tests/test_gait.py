"""The default moment of a walk push: the first mid-stance once the walk has reached its
speed (:mod:`animtool.gait`), on a synthetic walk that starts from rest and on a captured one."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from animtool.gait import SPEED_REACHED_FRACTION, choose_push_time, first_mid_stance_at_speed, stance_speeds
from cli_helpers import animtool

def _mocap_dir() -> Path:
    from animtool import paths

    shared = paths.shared_dir()
    return (shared / "data" / "mocap") if shared is not None else Path("/nonexistent")


MOCAP = _mocap_dir()


@dataclass
class _Stance:
    foot: str
    heel_strike_s: float
    toe_off_s: float
    mid_stance_s: float
    complete: bool = True


@dataclass
class _Walk:
    """The parts of a retargeted walk the gait finder reads: frames, root path, stances."""

    fps: float
    q: np.ndarray
    stances: list = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.q)

    def frame_at(self, t_s: float) -> int:
        return int(np.clip(round(t_s * self.fps), 0, self.frames - 1))


def _walk_from_rest(fps: float = 100.0, steady_mps: float = 1.2, ramp_s: float = 1.6, total_s: float = 5.0):
    """A root path that accelerates from rest to ``steady_mps`` over ``ramp_s`` (smoothly),
    and stances of 0.6 s alternating every 0.5 s from 0.2 s."""
    t = np.arange(int(total_s * fps) + 1) / fps
    u = np.clip(t / ramp_s, 0.0, 1.0)
    speed = steady_mps * (3 * u ** 2 - 2 * u ** 3)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / fps)])
    q = np.zeros((len(t), 7))
    q[:, 0] = x
    stances = []
    for k, hs in enumerate(np.arange(0.2, total_s - 0.7, 0.5)):
        stances.append(_Stance(foot="LeftFoot" if k % 2 == 0 else "RightFoot", heel_strike_s=float(hs),
                               toe_off_s=float(hs + 0.6), mid_stance_s=float(hs + 0.3)))
    return _Walk(fps=fps, q=q, stances=stances), speed


def test_the_push_waits_for_the_walk_to_reach_its_speed():
    walk, _ = _walk_from_rest()
    speeds = stance_speeds(walk)
    steady = float(np.median([s.speed_mps for s in speeds]))
    m = first_mid_stance_at_speed(walk)
    assert m is not None and m.event == "mid_stance"
    chosen = next(s for s in speeds if s.mid_stance_s == m.time_s)
    assert chosen.speed_mps >= SPEED_REACHED_FRACTION * steady
    # every earlier stance is slower than that: the walk had not reached its speed
    assert all(s.speed_mps < SPEED_REACHED_FRACTION * steady for s in speeds if s.mid_stance_s < m.time_s)
    assert m.time_s > 0.5  # not the walk's first stance, which starts from rest
    assert m.foot == chosen.foot and "mid-stance" in m.how


def test_given_time_and_fallback():
    walk, _ = _walk_from_rest()
    assert choose_push_time(walk, 1.234, 0.267).time_s == 1.234
    assert choose_push_time(walk, 1.234, 0.267).event == "given"
    walk.stances = []  # no complete stance: the preset's time
    m = choose_push_time(walk, None, 0.267)
    assert m.event == "preset" and m.time_s == 0.267


def test_a_walk_at_constant_speed_is_pushed_at_its_first_mid_stance():
    walk, _ = _walk_from_rest(ramp_s=1e-6)
    m = first_mid_stance_at_speed(walk)
    assert m.time_s == pytest.approx(walk.stances[0].mid_stance_s)


@pytest.mark.slow
@pytest.mark.skipif(not MOCAP.is_dir(), reason="no mocap clips")
def test_generate_on_a_captured_walk_reports_the_gait_event(tmp_path):
    r = animtool("generate", "--clip", str(MOCAP / "cmu_16_15_walk_daz43.bvh"), "--push", "walk-push-behind-120Ns",
                 "--duration", "1.0", "-o", str(tmp_path / "w"), "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    pm = rep["walk"]["push_moment"]
    assert pm["event"] == "mid_stance"
    assert rep["walk"]["takeover_s"] == pytest.approx(pm["time_s"], abs=0.5 / rep["fps"])
    assert pm["stance_speed_mps"] >= SPEED_REACHED_FRACTION * pm["steady_speed_mps"]
    assert rep["walk"]["walk_speed_mps"] > 0.5  # pushed while walking, not before the walk began
    assert "mid-stance of" in r.stderr
