"""The front end's errors: each is one line for a person, and the command line exits with 2.

``hradviz.cli.main`` turns every one of them (and the solver's ``SceneError``)
into ``hradviz COMMAND: error: MESSAGE`` on stderr and exit status 2.
"""
from __future__ import annotations

__all__ = ["ResultError", "SweepError", "UsageError"]


class ResultError(Exception):
    """A result folder, file or field that cannot be shown.

    The message is one line naming the folder or file and what is wrong.
    """


class SweepError(Exception):
    """A sweep or a batch that cannot run as asked: the message is one line."""


class UsageError(Exception):
    """A command-line argument that cannot be used."""
