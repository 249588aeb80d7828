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
