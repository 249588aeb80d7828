"""Write a rig as MJCF: ``python -m animtool.falling -o humanoid.xml [--rig R] [--height H] [--mass M]``.

Exit codes as the ``animtool`` command: 0 written, 2 bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animtool.falling",
                                 description="Write the rig as MJCF (MuJoCo's model format) for simulating it further.")
    ap.add_argument("-o", "--out", required=True, help="the .xml file to write")
    ap.add_argument("--rig", default="humanoid", help="rig name in rigs/ or a YAML path [default: humanoid]")
    ap.add_argument("--height", type=float, default=None, help="body height [m] (rescales the rig)")
    ap.add_argument("--mass", type=float, default=None, help="body mass [kg] (rescales the rig)")
    a = ap.parse_args(argv)
    from ..errors import AnimtoolError
    from ..rig import load_rig
    from .mjcf import write_mjcf

    try:
        path = write_mjcf(load_rig(a.rig, height_m=a.height, mass_kg=a.mass), a.out)
    except AnimtoolError as exc:
        sys.stderr.write(f"animtool: error: {exc}\n")
        return exc.exit_code
    sys.stderr.write(f"wrote {path}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
