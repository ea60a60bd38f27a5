"""sphflume: 2D weakly compressible SPH for turbulent open-channel flow over rough beds.

The C++ engine (``sphflume._core``) does the neighbour search, the pair sums and the time
integration; this package builds scenes and flumes, runs cases and extracts profiles.
"""

from __future__ import annotations

import os as _os

# OpenMP threads that wait at a barrier spin briefly, then sleep: with the other core busy, a
# spinning 2-thread run fell to a third of a 1-thread run, a passive one stays ahead of it
# (benchmarks/results/bench_step.md, busy second core), and the run-time thread count moves a
# contended run to fewer threads. A short spin first (GOMP_SPINCOUNT = 3000, some 30 us)
# saves the sleeping thread's wake-up at the start of most of a step's ~30 parallel regions:
# 1.06-1.14 times on the small cases on two threads, the flume set unchanged, a busy core no
# slower (README, Step cost). The runtime reads these when the engine loads, so they are set
# before the import; a wait policy or spin count set by the user wins (and one set alone is
# not completed by the other: GOMP_SPINCOUNT would override OMP_WAIT_POLICY=ACTIVE).
if "OMP_WAIT_POLICY" not in _os.environ and "GOMP_SPINCOUNT" not in _os.environ:
    _os.environ["GOMP_SPINCOUNT"] = "3000"
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from sphflume._core import __version__ as _core_version
from sphflume.scenes import Scene, couette_channel, poiseuille_channel, still_tank
from sphflume.simulation import Simulation, make_config, set_threads


def _version() -> str:
    """The version has one source, pyproject.toml: the build compiles it into the engine, and
    the installed distribution's metadata carries it too."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sphflume")
    except PackageNotFoundError:  # pragma: no cover - not installed (a source tree on the path)
        return _core_version


__version__: str = _version()

__all__ = [
    "Scene",
    "Simulation",
    "__version__",
    "couette_channel",
    "make_config",
    "poiseuille_channel",
    "set_threads",
    "still_tank",
]

if _core_version not in (__version__, "unknown"):  # pragma: no cover - broken install
    raise ImportError(
        f"sphflume {__version__} found its C++ engine at version {_core_version}; reinstall"
    )
