"""Errors pqcad reports to users.

Every error a user can cause (bad file, bad mesh, impossible parameters) is raised as a
:class:`PqcadError` subclass whose message is one line naming the file and the problem.
The CLI prints ``pqcad: <message>`` and exits with :attr:`PqcadError.exit_code`; it never
shows a traceback for these.
"""
from __future__ import annotations

#: the documented exit codes: done, internal error (a pqcad bug), bad input, target not
#: reached or panels rejected
EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_NOT_REACHED = 0, 1, 2, 3


class PqcadError(Exception):
    """Base class of user-facing errors (exit code 2: bad input)."""

    exit_code = 2

    def __init__(self, message: str, path: str | None = None):
        self.path = None if path is None else str(path)
        text = " ".join(str(message).split())  # always one line
        super().__init__(f"{self.path}: {text}" if self.path else text)


class InputError(PqcadError):
    """The input file, mesh or parameter is unusable (exit code 2)."""


class UmbilicEverywhere(InputError):
    """The face is umbilic everywhere (a sphere or plane patch): no lines of curvature exist.

    A curvature network cannot be drawn, but the face can still be panelled (any layout
    is as good as any other there): ``pqcad panelize`` goes on with the grid."""


class MeshError(InputError):
    """A mesh fails validation (indices out of range, NaN, non-manifold, ...)."""


class NotReachedError(PqcadError):
    """A solver stopped before its target (exit code 3); outputs are still written, marked."""

    exit_code = 3


class InternalError(PqcadError):
    """pqcad's own output failed a check (e.g. a written STEP that does not read back): exit code 1."""

    exit_code = 1
