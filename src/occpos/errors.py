"""Errors a user can act on, and the exit codes the CLI maps them to.

Every error raised for bad input is an :class:`OccposError` whose message is one line naming the file, the
line or field, and what was expected. The CLI prints ``occpos: error: <message>`` on stderr (no traceback) and
exits with the error's code.

Exit codes (also in the README):

====  =====================================================================
0     success
1     unexpected internal error (a bug: please report it with the traceback from ``OCCPOS_DEBUG=1``)
2     wrong command-line usage (typer/click)
3     bad input file or data (:class:`InputError`)
4     a frame source or broker cannot be opened or read (:class:`SourceError`)
5     a computation could not produce a valid result (:class:`CalibrationError`, fitting refused)
130   interrupted (Ctrl-C / SIGTERM); outputs written so far are complete and readable
====  =====================================================================
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2
EXIT_INPUT = 3
EXIT_SOURCE = 4
EXIT_COMPUTE = 5
EXIT_INTERRUPTED = 130


class OccposError(Exception):
    """Base class: a one-line, user-facing message and an exit code."""

    exit_code: int = EXIT_INPUT

    def __init__(self, message: str, exit_code: int | None = None) -> None:
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class InputError(OccposError):
    """A file or value given by the user is malformed or inconsistent (exit 3)."""

    exit_code = EXIT_INPUT


class SourceError(OccposError):
    """A video file, camera, stream or broker cannot be opened or read (exit 4)."""

    exit_code = EXIT_SOURCE


class CalibrationError(OccposError):
    """Calibration or fitting could not produce a valid result (exit 5)."""

    exit_code = EXIT_COMPUTE


def where(path: object, line: int | None = None, field: str | None = None) -> str:
    """Format a location prefix ``path:line: field`` for error messages."""
    s = str(path)
    if line is not None:
        s += f":{line}"
    if field:
        s += f": {field}"
    return s
