"""cProfile of a planted and a stepped clip, written beside this file.

    python bench/profiles.py [--presets push-behind-30Ns,push-behind-120Ns]

Each preset is generated once unprofiled (so its QP data is compiled and cached), then
once under cProfile; ``bench/profile_<preset>.txt`` gets the functions by own time and
by cumulative time. Pinocchio's functions (Boost.Python) do not appear in cProfile: their
time is in their caller's own time (``FrameComputer.compute``, ``WrenchAtStepEnd.end_state``).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

def profile(name: str) -> Path:
    from animtool.balance.compiled import cache_dir
    from animtool.generate import generate
    from animtool.presets import load_preset
    from animtool.quiet import silence_stdout
    from animtool.rig import load_rig

    rig = load_rig()
    with silence_stdout():
        generate(rig, load_preset(name), rig.pose_q("standing"))
    lock = cache_dir() / "compiling.lock"
    while lock.exists():  # the compiles it started, in the background
        time.sleep(0.5)
    pr = cProfile.Profile()
    with silence_stdout():
        pr.enable()
        res = generate(rig, load_preset(name), rig.pose_q("standing"))
        pr.disable()
    s = io.StringIO()
    s.write(f"# cProfile of generate({name}): {res.outcome}, {res.footsteps} steps, "
            f"{res.clip.duration_s:.2f} s clip\n")
    st = pstats.Stats(pr, stream=s)
    st.sort_stats("tottime").print_stats(30)
    st.sort_stats("cumulative").print_stats(40)
    out = Path(__file__).resolve().parent / f"profile_{name}.txt"
    out.write_text(s.getvalue())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="push-behind-30Ns,push-behind-120Ns")
    a = ap.parse_args(argv)
    for name in a.presets.split(","):
        print(f"wrote {profile(name)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
