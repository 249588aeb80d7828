"""One exception tree for everything a user can get wrong.

Every error a user can cause derives from :class:`AnimtoolError`. The CLI prints
``animtool: error: <message>`` on one line and exits with :attr:`AnimtoolError.exit_code`
(2 for bad input), never with a traceback. Messages name the file (and line where there
is one) and list what is valid.
"""

from __future__ import annotations

from collections.abc import Iterable


class AnimtoolError(Exception):
    """Base of all user-facing errors. ``exit_code`` is what the CLI returns."""

    exit_code = 2

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None):
        self.message = message
        self.path = path
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:  # one line, location first
        where = ""
        if self.path is not None:
            where = f"{self.path}"
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        return (where + self.message).replace("\n", " ")


class InputError(AnimtoolError):
    """A file or value given by the user is missing, malformed or impossible."""


class RigError(InputError):
    """A rig file is malformed, or a joint/body name is not in the rig."""


class PresetError(InputError):
    """A push preset (or an override) is malformed or impossible."""


class PoseError(InputError):
    """A start pose cannot be resolved."""


class BvhError(InputError):
    """A BVH file is malformed."""


class OutputError(AnimtoolError):
    """An output cannot be written (exists without --force, folder not writable)."""


class SolverError(AnimtoolError):
    """A solver name is unknown or the solver is not available."""


def outputs_exist(paths: Iterable[object]) -> "OutputError":
    """The error for outputs that are there already (no silent overwrite), in the singular
    or the plural."""
    names = [str(p) for p in paths]
    return OutputError(f"{short_list(names)} {'exists' if len(names) == 1 else 'exist'}; use --force to overwrite")


def choices(valid: Iterable[str]) -> str:
    """Format a list of valid names for an error message."""
    names = sorted(valid)
    return ", ".join(names) if names else "(none)"


SHORT_LIST_NAMES = 60
"""Names an error message lists before it says how many more there are (a file with
100 000 joints must not print a line of 800 kB)."""


def short_list(names: Iterable[str], n: int = SHORT_LIST_NAMES) -> str:
    """The first ``n`` names joined with commas, then ``... (K more)``."""
    names = list(names)
    out = ", ".join(names[:n])
    return out + (f", ... ({len(names) - n} more)" if len(names) > n else "")


def caused_by_interrupt(e: BaseException | None) -> bool:
    """True when a KeyboardInterrupt is in the exception's cause/context chain: CasADi's
    C++ layer turns a SIGINT landing inside a call into ``SystemError: ... returned a
    result with an exception set``, which must still end the run as an interrupt."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False
