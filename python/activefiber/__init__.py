"""activefiber: a long flexible fiber in an active fluid.

The model of chromatin in the nucleoplasm from Weady, Stein, Zidovska & Shelley: a Q-tensor
active suspension coupled to an elastic fiber through immersed-boundary forces, confined in a
sphere or in a periodic box. The numerical engine is Rust (``activefiber._engine``); this
package holds the Python API, the driver, the closure fit, stability analysis and figures.

Pure-Python modules (``stability``, ``analysis``, ``errors``) import without the engine.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("activefiber")
except _metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.1.0"

from .errors import ActiveFiberError, NumericalError, SceneError  # noqa: E402

__all__ = [
    "__version__",
    "ActiveFiberError",
    "NumericalError",
    "SceneError",
    "Scene",
    "Simulation",
    "open_run",
    "set_num_threads",
    "get_num_threads",
]


def __getattr__(name):
    # Scene, Simulation and open_run import h5py and the engine: load them on first use.
    if name == "Scene":
        from .scene import Scene

        return Scene
    if name == "Simulation":
        from .simulation import Simulation

        return Simulation
    if name == "open_run":
        from .output import open_run

        return open_run
    raise AttributeError(f"module 'activefiber' has no attribute {name!r}")


def set_num_threads(n: int) -> None:
    """Set the number of worker threads of the Rust engine (default: ``ACTIVEFIBER_NUM_THREADS``
    or all cores). Results do not depend on it beyond round-off."""
    import os

    from . import _engine

    import operator

    most = 64 * (os.cpu_count() or 1)
    try:
        count = operator.index(n)
    except TypeError:
        count = None
    if count is None or not 1 <= count <= most:
        raise ValueError(f"n = {n!r} is not allowed; expected an integer in [1, {most}] (64 per core)")
    _engine.set_num_threads(count)


def get_num_threads() -> int:
    """Number of worker threads the Rust engine uses."""
    from . import _engine

    return _engine.get_num_threads()
