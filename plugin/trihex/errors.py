"""The base of every user-facing error of trihex.

A :class:`TrihexError` is a problem with the user's input (a property, a file, a table, an
option): its message is one line that names the problem and the fix. The CLI prints it and
exits with code 2; any other exception is a bug and keeps its traceback.
"""
from __future__ import annotations


class TrihexError(ValueError):
    """A user-facing error whose message is one line naming the problem and the fix.

    It derives from ``ValueError`` so that callers catching bad values keep working.
    """
