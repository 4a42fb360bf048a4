"""Exceptions for user-facing errors.

Anything a user can cause (a bad file, a wrong column, a parameter out of range) raises a
:class:`ClogkitError` subclass with a message that reads as one line. The CLI prints that
line and exits with status 2, without a traceback. Programming errors are left as the
ordinary Python exceptions they are.
"""

from __future__ import annotations

import functools
import os
import warnings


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


def renamed_keywords(**renames):
    """Decorator: accept the old names of renamed keyword arguments for one release.

    ``renames`` maps each old name to its new name, or to ``(new_name, convert)`` when the
    unit changed too (``convert`` turns an old value into the new unit). A call with the
    old name warns (:class:`DeprecationWarning`, "X is the old name of Y") and goes on
    with the new one; giving both names is refused.
    """
    table = {old: new if isinstance(new, tuple) else (new, None) for old, new in renames.items()}

    def wrap(func):
        @functools.wraps(func)
        def call(*args, **kwargs):
            for old, (new, convert) in table.items():
                if old not in kwargs:
                    continue
                value = kwargs.pop(old)
                if new in kwargs:
                    raise ParameterError(f"{old} is the old name of {new}: give one, not both")
                warnings.warn(
                    f"{old} is the old name of {new} (deprecated): use {new}",
                    DeprecationWarning,
                    stacklevel=2,
                )
                kwargs[new] = value if convert is None else convert(value)
            return func(*args, **kwargs)

        return call

    return wrap
