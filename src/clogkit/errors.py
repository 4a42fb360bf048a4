"""Exceptions for user-facing errors.

Anything a user can cause (a bad file, a wrong column, a parameter out of range) raises a
:class:`ClogkitError` subclass with a message that reads as one line. The CLI prints that
line and exits with status 2, without a traceback. Programming errors are left as the
ordinary Python exceptions they are.
"""

from __future__ import annotations

import os


class ClogkitError(Exception):
    """Base class of all user-facing errors raised by clogkit."""


class ClogkitWarning(UserWarning):
    """Something clogkit did on the user's behalf that they should know about (input it
    skipped, a default it chose); the CLI prints each as one ``note:`` line on stderr."""


class InputError(ClogkitError):
    """A file or folder that cannot be used: missing, corrupt, wrong layout.

    Parameters
    ----------
    path : str or os.PathLike
        The offending file; it is named at the start of the message.
    problem : str
        What is wrong with it, in words a user can act on.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class TableError(ClogkitError):
    """A table that does not meet its contract (missing or mistyped columns)."""


class ParameterError(ClogkitError, ValueError):
    """A parameter outside its allowed range."""


class FitError(ClogkitError):
    """A fit that cannot be done on the data given (degenerate data, no convergence)."""
