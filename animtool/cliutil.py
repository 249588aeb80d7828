"""What every ``animtool`` command shares: click's context settings, the -q/-v state and
logging, messages on stderr, strict JSON on stdout, and making an output's folder.

The commands (:mod:`animtool.cli`, :mod:`animtool.commands_batch`,
:mod:`animtool.commands_retarget`) import these from here, so none imports another."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

import click

from .errors import OutputError

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}

log = logging.getLogger("animtool")


class _State:
    verbose = 0
    quiet = False


STATE = _State()


def _use_color() -> bool:
    return "NO_COLOR" not in os.environ and sys.stderr.isatty()


def info(msg: str) -> None:
    """A message for people, on stderr (suppressed by -q)."""
    if not STATE.quiet:
        click.echo(msg, err=True, color=_use_color())


class _EchoHandler(logging.Handler):
    """Log records as ``animtool: <level>: <message>`` on the current stderr (click's echo
    looks the stream up at each call, so a test runner's captured stderr gets them too)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            click.echo(f"animtool: {record.levelname.lower()}: {record.getMessage()}", err=True)
        except Exception:  # noqa: BLE001 - logging must never end a run
            self.handleError(record)


def configure_logging() -> None:
    """The ``animtool`` logger's level from -q/-v: warnings by default, -v info (timings,
    what was chosen), -vv debug (resolved settings); -q errors only."""
    level = logging.ERROR if STATE.quiet else {0: logging.WARNING, 1: logging.INFO}.get(STATE.verbose, logging.DEBUG)
    log.setLevel(level)
    if not any(isinstance(h, _EchoHandler) for h in log.handlers):
        log.addHandler(_EchoHandler())
    log.propagate = False


def emit_json(obj) -> None:
    """``obj`` as strict JSON on stdout (:func:`animtool.jsonio.dumps`: non-finite floats as null)."""
    from .jsonio import dumps

    click.echo(dumps(obj))


def verbosity(f):
    """-q/-v on a subcommand too (``animtool generate -q`` as well as ``animtool -q generate``)."""

    def set_quiet(ctx, param, value):
        if value:
            STATE.quiet = True
            configure_logging()
        return value

    def set_verbose(ctx, param, value):
        STATE.verbose += value or 0
        configure_logging()
        return value

    f = click.option("-q", "--quiet", "quiet_", is_flag=True, expose_value=False, callback=set_quiet,
                     help="Only errors and warnings on stderr.")(f)
    f = click.option("-v", "--verbose", "verbose_", count=True, expose_value=False, callback=set_verbose,
                     help="More messages (-v: choices and timings, -vv: resolved settings).")(f)
    return f


def _prepare_dir(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create folder {str(path.parent)!r}: {e.strerror}") from None
    if not os.access(path.parent, os.W_OK):
        raise OutputError(f"folder {str(path.parent)!r} is not writable")
