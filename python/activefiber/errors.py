"""The exception hierarchy of activefiber.

Invalid arguments to array functions raise the built-in ``ValueError`` with the argument's name;
the classes here cover the rest:

- ``ActiveFiberError``: base class of everything the package raises on purpose.
- ``SceneError`` (also a ``ValueError``): every problem found in a scene, reported at once.
- ``NumericalError``: a blow-up or NaN during a run, with the step, time and field.

The Rust engine raises these by name (``crates/py/src/errors.rs``).
"""

from __future__ import annotations

import reprlib

#: How a problem shows its value: nested tables a few levels deep and long strings cut short, so
#: a hostile value (tables nested 100 000 deep, a megabyte string) gives a readable message
#: instead of a RecursionError from ``repr``.
_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxstring, _SHOW.maxother, _SHOW.maxdict, _SHOW.maxlist = 3, 120, 120, 8, 12


def shown(value) -> str:
    """``repr(value)``, shortened for a message."""
    try:
        return _SHOW.repr(value)
    except RecursionError:
        return f"<a {type(value).__name__} nested too deeply to show>"


class ActiveFiberError(Exception):
    """Base class of activefiber's own errors."""


class SceneError(ActiveFiberError, ValueError):
    """A scene with one or more invalid fields.

    ``problems`` lists each as ``(field, value, allowed)``; the message shows all of them.
    """

    def __init__(self, problems):
        if isinstance(problems, str):
            problems = [(None, None, problems)]
        self.problems = list(problems)
        lines = []
        for field, value, allowed in self.problems:
            if field is None:
                lines.append(f"  - {allowed}")
            else:
                lines.append(f"  - {field} = {shown(value)}: {allowed}")
        super().__init__(f"{len(self.problems)} problem(s) in the scene:\n" + "\n".join(lines))


class NumericalError(ActiveFiberError):
    """A numerical failure (NaN, blow-up) with where it happened, when known."""

    def __init__(self, message, *, step=None, time=None, field=None):
        self.step, self.time, self.field = step, time, field
        where = ", ".join(
            f"{k} {v}" for k, v in (("step", step), ("time", time), ("field", field)) if v is not None
        )
        super().__init__(f"{message} ({where})" if where else message)
