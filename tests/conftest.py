import os

import numpy as np
import pytest

os.environ.setdefault("NO_COLOR", "1")


# "package" scope in this folder's conftest: one instance for every test under tests/ in a run.


@pytest.fixture(scope="package")
def rig():
    from animtool.rig import load_rig

    return load_rig()


@pytest.fixture(scope="package")
def standing(rig):
    return rig.pose_q("standing")


@pytest.fixture(scope="package")
def run_of(rig, standing):
    """``run_of(preset, *overrides, duration_s=None)``: the generated clip of a preset from
    the standing pose (a GenerateResult), made once per test run and shared by every test
    that asks for the same arguments (read it, do not change it)."""
    from animtool.generate import generate
    from animtool.presets import load_preset

    made = {}

    def get(name: str, *overrides: str, duration_s: float | None = None):
        key = (name, overrides, duration_s)
        if key not in made:
            kw = {} if duration_s is None else {"duration_s": duration_s}
            made[key] = generate(rig, load_preset(name, list(overrides)), standing, **kw)
        return made[key]

    return get


@pytest.fixture(scope="package")
def default_run(run_of):
    """The default job (30 Ns from behind, 3 s), generated once per test run."""
    return run_of("push-behind-30Ns")


@pytest.fixture()
def rng():
    return np.random.default_rng(1234)


def in_range_sinusoids(rig, frames: int, fps: float, *, margin: float, amp_frac: float, amp_max: float,
                       freq_hz: float, phase_per_dof: float) -> np.ndarray:
    """(frames, nq): the standing pose with a smooth sinusoid on every joint angle, kept
    ``margin`` [rad] inside its range; the root is left at the standing placement."""
    q0 = rig.pose_q("standing")
    t = np.arange(frames) / fps
    q = np.tile(q0, (frames, 1))
    for s in rig.joints:
        for i in range(s.nq):
            k = s.idx_q + i
            lo, hi = s.lower_rad[i], s.upper_rad[i]
            c = float(np.clip(q0[k], lo + margin, hi - margin))
            amp = amp_frac * min(amp_max, c - lo, hi - c)
            q[:, k] = c + amp * np.sin(2 * np.pi * freq_hz * t + phase_per_dof * k)
    return q
