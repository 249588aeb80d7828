"""The console entry point: imports the CLI under a Ctrl-C guard.

Importing :mod:`animtool.cli` pulls in numpy and click (Pinocchio and CasADi come later,
inside the commands, where :class:`animtool.cli.AnimtoolGroup` handles an interrupt); a
Ctrl-C during that import would otherwise print a traceback.
"""

from __future__ import annotations

import sys


def main() -> None:
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("animtool: interrupted\n")
        sys.exit(130)
    cli_main()
