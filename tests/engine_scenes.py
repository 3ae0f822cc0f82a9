"""Scenes for driving `_engine.Stepper` directly in tests.

Built from the scene's dataclasses without validation, because engine tests use grids below the
scene's minimum (n = 8) and parameters the scene schema does not offer.
"""

from activefiber.scene import Domain, Fiber, Scene, Suspension, Time


def engine_scene(n, length, dt, *, kind="periodic", kernel="bkp6", suspension=None, fiber=None):
    """A `Scene` with the given grid, step and section fields (dicts of field values)."""
    return Scene(domain=Domain(kind=kind, n=n, length=length, kernel=kernel), time=Time(dt=dt),
                 suspension=Suspension(**(suspension or {})), fiber=Fiber(**(fiber or {})))
