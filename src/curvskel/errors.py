"""Exceptions raised by curvskel.

Bad *arguments* raise the built-in ``ValueError`` / ``TypeError``. Bad *files*
and algorithmic outcomes that the user must act on raise a subclass of
:class:`CurvskelError`, so a caller can catch everything curvskel-specific
with one ``except CurvskelError``. Every warning curvskel gives about the data
or the result is a :class:`CurvskelWarning`, so a caller can filter curvskel's
alone (``warnings.simplefilter("ignore", curvskel.CurvskelWarning)``).
"""

from __future__ import annotations

import re

__all__ = [
    "CurvskelError",
    "CloudFormatError",
    "IntrinsicsError",
    "OutputError",
    "CurvskelWarning",
    "CurvskelDeprecationWarning",
    "one_line",
]


class CurvskelError(Exception):
    """Base class of every curvskel-specific error."""


class CloudFormatError(CurvskelError, ValueError):
    """A point-cloud file is missing, truncated, or not in the format it claims."""


class IntrinsicsError(CurvskelError, ValueError):
    """Camera intrinsics for a depth image are missing or invalid."""


class OutputError(CurvskelError, OSError):
    """Results could not be written where the user asked."""


class CurvskelWarning(UserWarning):
    """A warning about the data or the result (a side of the surface guessed, duplicate
    points, a reference that does not fit the frame, ...); the command line prints each
    as one ``curvskel: warning:`` line. The contact solver's non-convergence stays a
    ``RuntimeWarning``."""


class CurvskelDeprecationWarning(CurvskelWarning, DeprecationWarning):
    """A name or a way of calling that still works and will go; the message says what to use
    instead. Hidden by default outside ``__main__``, as every ``DeprecationWarning`` is, and
    filtered with the rest of curvskel's as a :class:`CurvskelWarning`."""


def one_line(text) -> str:
    """``text`` (any object, as ``str``) with every run of whitespace, newlines included, replaced
    by one space: how every message of curvskel is shown (the command line's ``error:`` line)."""
    return re.sub(r"\s+", " ", str(text)).strip()
