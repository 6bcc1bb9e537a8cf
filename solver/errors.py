"""Errors the user can act on: bad input, exhausted budgets, non-finite results."""
from __future__ import annotations


class SceneError(ValueError):
    """A scene file that cannot be used as written.

    The message is one line naming the file, the table (surface or importance
    source) and the field, so the command line can print it as it is.

    Parameters
    ----------
    path : str or os.PathLike
        The file at fault.
    message : str
        What is wrong, in words a user can act on.
    where : str, optional
        The table at fault, e.g. ``"surface 'floor'"`` or ``"importance 'cam'"``.
    field : str, optional
        The key at fault, e.g. ``"reflectance"``.

    Attributes
    ----------
    path, message, where, field : str (where and field may be None)
        The parameters (``path`` as a string), for callers that word the error
        their own way (the command line names its options).

    Examples
    --------
    >>> error = SceneError("a.toml", "must be in [0, 1)", "surface 'floor'", "reflectance")
    >>> str(error)
    "a.toml: surface 'floor': field 'reflectance': must be in [0, 1)"
    >>> error.message
    'must be in [0, 1)'
    """

    def __init__(self, path, message, where=None, field=None):
        self.path, self.where, self.field = str(path) or "<code>", where, field
        self.message = message
        parts = [self.path]
        if where is not None:
            parts.append(where)
        if field is not None:
            parts.append(f"field {field!r}")
        super().__init__(": ".join(parts + [message]))


class NonFiniteError(FloatingPointError):
    """A NaN or infinity reached the solution; the message names the element or link."""


class BudgetError(MemoryError):
    """A solve that would exceed its link or memory budget; the message says which
    setting to change, and it is raised before the memory is spent."""


class ConfigError(ValueError):
    """A solver setting out of its range (``config.check_config``).

    Parameters
    ----------
    setting : str
        The ``SolverConfig`` field at fault, e.g. ``"tol"``.
    message : str
        What is wrong, e.g. ``"must be a finite number > 0, not nan"``.

    Examples
    --------
    >>> str(ConfigError("tol", "must be a finite number > 0, not nan"))
    "setting 'tol' must be a finite number > 0, not nan"
    """

    def __init__(self, setting, message):
        self.setting, self.message = setting, message
        super().__init__(f"setting {setting!r} {message}")
