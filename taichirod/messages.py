"""One-line renderings of an exception for the command line and the records (layer 0)."""

from __future__ import annotations


def one_line(exc) -> str:
    """The whole message on one line (line breaks and runs of spaces become one space)."""
    return " ".join(str(exc).split())


def first_line(exc: BaseException, limit: int | None = 200) -> str:
    """The message's first line (the exception's type name when empty), at most `limit` characters:
    for a third-party parser's error, whose later lines are context."""
    lines = str(exc).strip().splitlines()
    text = lines[0] if lines else type(exc).__name__
    return text if limit is None else text[:limit]
