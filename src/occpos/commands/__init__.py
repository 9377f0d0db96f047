"""CLI commands, one module per pipeline stage; each exposes ``register(app)``.

Import only typer (and the standard library) at module level: heavy modules are imported inside commands.

Option values are usage errors (exit 2, README "Exit codes"): a number out of its range or not finite
(:func:`number`, a typer callback), a malformed option text (:func:`option_value`), options that need or exclude
each other (:func:`usage`). Bad files are input errors (exit 3).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import typer

_T = TypeVar("_T")


def usage(message: str, option: str | None = None) -> typer.BadParameter:
    """A usage error (exit 2) for ``option`` (or the command line) to ``raise``."""
    return typer.BadParameter(message, param_hint=option)


def number(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False) -> Callable[[Any], Any]:
    """A typer ``callback`` accepting None or a finite number within [lo, hi] (``lo_open``/``hi_open``: the
    bound itself excluded); anything else (NaN, inf, out of range) is a usage error naming the range."""
    lo_s = "" if lo is None else f"{'>' if lo_open else '>='} {lo:g}"
    hi_s = "" if hi is None else f"{'<' if hi_open else '<='} {hi:g}"
    want = " and ".join(s for s in (lo_s, hi_s) if s)

    def check(value):  # noqa: ANN001, ANN202 - typer passes the parsed value (int, float or None)
        if value is None:
            return value
        below = lo is not None and (value <= lo if lo_open else value < lo)
        above = hi is not None and (value >= hi if hi_open else value > hi)
        if not math.isfinite(value) or below or above:
            raise typer.BadParameter(f"expected a finite number{' ' + want if want else ''}, got {value}")
        return value

    return check


def option_value(parse: Callable[..., _T], *args: Any) -> _T:
    """``parse(*args)`` for an option's text; its InputError (a malformed value) becomes a usage error."""
    from occpos.errors import InputError

    try:
        return parse(*args)
    except InputError as exc:
        raise typer.BadParameter(str(exc)) from None


def web_address(value: str | None) -> str | None:
    """A typer ``callback`` for ``--web HOST:PORT``: a malformed address is a usage error (exit 2), one that
    cannot be listened on (a port in use) a source error (exit 4), both before the job opens anything."""
    if value is None:
        return value
    from occpos.app.web.address import check_free, parse_address

    check_free(option_value(parse_address, value))  # a port in use: SourceError (exit 4) before any output
    return value
