import os

import numpy as np
import pytest

os.environ.setdefault("NO_COLOR", "1")


@pytest.fixture(scope="session")
def rig():
    from animtool.rig import load_rig

    return load_rig()


@pytest.fixture(scope="session")
def standing(rig):
    return rig.pose_q("standing")


@pytest.fixture(scope="session")
def default_run(rig, standing):
    """The default job (30 Ns from behind, 3 s), run once for the session."""
    from animtool.generate import generate
    from animtool.presets import load_preset

    return generate(rig, load_preset("push-behind-30Ns"), standing)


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
