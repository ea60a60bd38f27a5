"""The public simulation object: a façade over the C++ engine.

Fields are zero-copy NumPy views of the engine's arrays; writing into them changes the state.
The engine reorders particles every step (cell sort), so follow a particle by its ``id``.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from sphflume import _core

#: The engine's thread count when the package was imported: OMP_NUM_THREADS when set in the
#: environment, else all cores. ``set_threads(0)`` returns to it.
DEFAULT_THREADS: int = int(_core.max_threads())


def set_threads(n: int) -> int:
    """Set the number of OpenMP threads of the engine for the whole process: every
    :class:`Simulation`, existing or later, runs its loops on ``n`` threads until the next
    call. ``n = 0`` means all cores (or OMP_NUM_THREADS when the environment sets it). A run
    gives bitwise the same result on any thread count. Returns the count now in force
    (1 without OpenMP)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"threads = {n!r}: must be an integer >= 0 (0 = all cores)")
    cores = os.cpu_count() or 1
    if n > 4 * cores:
        raise ValueError(f"threads = {n}: more than 4 times the {cores} cores of this machine")
    _core.set_num_threads(int(n) if n > 0 else DEFAULT_THREADS)
    return int(_core.max_threads())


#: State fields that fully determine the future of a run (besides the clock).
STATE_FIELDS = ("position", "velocity", "density", "pressure", "mass", "wall_velocity", "kind", "id")
# State of the kept neighbour list (Config.list_reuse), saved and restored when present.
LIST_FIELDS = ("list_origin", "list_wrap")


def make_config(params: Mapping[str, Any]) -> _core.Config:
    """Build and validate an engine configuration from a mapping of key -> value.

    Unknown keys, wrong types and out-of-range values raise ``ValueError`` naming the key.
    """
    if not isinstance(params, Mapping):
        raise ValueError(f"parameters must be a mapping of key -> value, got {type(params).__name__}")
    cfg = _core.Config()
    keys = _core.Config.keys()
    for key, value in params.items():
        if key not in keys:
            close = difflib.get_close_matches(str(key), keys, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ValueError(f"unknown parameter '{key}'{hint}; allowed: {', '.join(sorted(keys))}")
        if key == "gravity":
            try:
                value = [float(g) for g in value]
            except (TypeError, ValueError):
                raise ValueError(f"gravity must be two numbers (gx, gy), got {value!r}") from None
        elif key == "buffer_profile":
            try:
                value = [float(f) for f in np.asarray(value, dtype=float).ravel()]
            except (TypeError, ValueError):
                raise ValueError(f"buffer_profile must be a sequence of numbers, got {value!r}") from None
        elif isinstance(value, np.generic):
            value = value.item()
        try:
            setattr(cfg, key, value)
        except TypeError as err:
            raise ValueError(f"{key} = {value!r}: {err}") from None
    cfg.validate()  # an unsupported combination of effects is refused by the engine when the
    # simulation is built (no pair loop for it), with a message naming the keys
    return cfg


def config_dict(cfg: _core.Config) -> dict[str, Any]:
    """All keys of a configuration with their resolved values."""
    return {k: getattr(cfg, k) for k in _core.Config.keys()}  # noqa: SIM118 - a list


class Simulation:
    """A 2D WCSPH simulation.

    Build it from particle arrays and a parameter mapping, or from a scene with
    :meth:`from_scene`. Its loops run on the process-wide thread count of
    :func:`set_threads`. ``kind`` is 0 for fluid and 1 for wall particles; ``wall_velocity``
    is the velocity wall particles show to the shear terms (the rough bed's ghost velocity).
    """

    def __init__(
        self,
        params: Mapping[str, Any],
        position: Any,
        velocity: Any,
        density: Any,
        mass: Any,
        kind: Any,
        wall_velocity: Any = None,
    ) -> None:
        self.config = make_config(params)
        arrays = {"position": position, "velocity": velocity, "density": density, "mass": mass}
        if wall_velocity is not None:
            arrays["wall_velocity"] = wall_velocity
        for name, arr in arrays.items():
            a = np.asarray(arr)
            if not np.issubdtype(a.dtype, np.number):
                raise ValueError(f"{name} must be numeric, got dtype {a.dtype}")
            if not np.isfinite(a).all():
                raise ValueError(f"{name} holds {int((~np.isfinite(a)).sum())} non-finite values")
        k = np.asarray(kind)
        if not np.issubdtype(k.dtype, np.number) or not np.isin(k, (0, 1)).all():
            raise ValueError("kind must be 0 (fluid) or 1 (wall) for every particle")
        self._sim = _core.Simulation(
            self.config, position, velocity, density, mass, np.asarray(kind, dtype=np.int64),
            wall_velocity,
        )
        # The engine runs the pair loop lazily; evaluate once so pressure and rates exist.
        self._sim.evaluate_rates_now()

    @classmethod
    def from_scene(cls, scene: Any, **overrides: Any) -> Simulation:
        params = dict(scene.params)
        params.update(overrides)
        return cls(
            params, scene.position, scene.velocity, scene.density, scene.mass, scene.kind,
            scene.wall_velocity,
        )

    # -- running -------------------------------------------------------------------------
    def advance(self, until: float, max_steps: int | None = None) -> int:
        """Step until the simulated time reaches ``until`` [s]; the GIL is released."""
        until = float(until)
        if not np.isfinite(until):
            raise ValueError(f"until must be a finite time, got {until}")
        if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) != max_steps
                                      or max_steps < 0):
            raise ValueError(f"max_steps = {max_steps!r}: must be an integer >= 0 or None "
                             "(no limit)")
        self.check_state()
        return int(self._sim.advance(until, -1 if max_steps is None else int(max_steps)))

    def step(self, n: int = 1) -> None:
        self.check_state()
        self._sim.step(int(n))

    def check_state(self) -> None:
        """Refuse a state written into the views that the engine cannot step, naming the
        field: non-finite values, a kind other than 0 or 1, a negative id, a non-positive
        density or mass, a speed of the order of the sound speed c0 or more."""
        for name in ("position", "velocity", "density", "pressure", "mass", "wall_velocity"):
            bad = ~np.isfinite(self.field(name))
            if bad.any():
                raise ValueError(f"field '{name}' holds {int(bad.sum())} non-finite values")
        kind = self.field("kind")
        if not np.isin(kind, (0, 1)).all():
            raise ValueError("field 'kind' holds values other than 0 (fluid) and 1 (wall)")
        if (self.field("id") < 0).any():
            raise ValueError("field 'id' holds negative values")
        for name in ("density", "mass"):
            if (self.field(name) <= 0).any():
                raise ValueError(f"field '{name}' holds values <= 0")
        v = self.field("velocity")
        speed = float(np.sqrt((v * v).sum(axis=1)).max()) if len(v) else 0.0
        if speed >= self.config.c0:
            raise ValueError(f"field 'velocity' holds a speed of {speed:.4g} m/s, not below the "
                             f"sound speed c0 = {self.config.c0:.4g} m/s of a weakly "
                             "compressible fluid")

    # -- state ---------------------------------------------------------------------------
    def field(self, name: str) -> np.ndarray:
        """Zero-copy view of a particle field (valid as long as this simulation lives)."""
        return self._sim.field(name)

    @property
    def field_names(self) -> list[str]:
        return list(self._sim.field_names())

    @property
    def time(self) -> float:
        return float(self._sim.time)

    @property
    def dt(self) -> float:
        return float(self._sim.dt)

    def stable_dt(self) -> float:
        """The time step the stability limits allow in the current state [s]."""
        return float(self._sim.stable_dt())

    @property
    def initial_dt(self) -> float:
        """The time step of the first step (the reference of the dt-collapse check) [s]."""
        return float(self._sim.initial_dt)

    @property
    def step_count(self) -> int:
        return int(self._sim.step_count)

    @property
    def size(self) -> int:
        return int(self._sim.size)

    @property
    def is_fluid(self) -> np.ndarray:
        return self.field("kind") == 0

    def get_state(self) -> dict[str, Any]:
        """A copy of everything needed to continue the run bit for bit."""
        state: dict[str, Any] = {name: self.field(name).copy() for name in STATE_FIELDS}
        state["time"] = self.time
        state["step_count"] = self.step_count
        state["initial_dt"] = self.initial_dt
        if self.buffer_velocity is not None:
            state["buffer_velocity"] = self.buffer_velocity
        if self._sim.has_wall_function:
            state["wall_function"] = np.asarray(self._sim.wall_function_state())
        for name in LIST_FIELDS:
            if name in self.field_names:
                # The kept neighbour list's origin (Config.list_reuse): a resumed run rebuilds
                # the very list this one keeps, and so steps on bitwise as it would.
                state[name] = self.field(name).copy()
        if "wall_density_mean" in self.field_names:
            # The bed's running mean density (numerics.wall_average_time > 0) carries over too.
            state["wall_density_mean"] = self.field("wall_density_mean").copy()
        if self.config.sps_lagged and "sps_stress" in self.field_names:
            # A lagged SPS stress is carried from one evaluation to the next: it is state.
            state["sps_stress"] = self.field("sps_stress").copy()
            if "eddy_viscosity_lagged" in self.field_names:
                # ... and so is the eddy viscosity the eddy-Laplacian form reads.
                state["eddy_viscosity_lagged"] = self.field("eddy_viscosity_lagged").copy()
        return state

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Write a state from :meth:`get_state` back (same particle count)."""
        for name in STATE_FIELDS:
            if name not in state:
                raise ValueError(f"state lacks field '{name}'")
            view = self._sim.field(name, True)
            value = np.asarray(state[name])
            if value.shape != view.shape:
                raise ValueError(f"state field '{name}' has shape {value.shape}, expected {view.shape}")
            view[...] = value
        for name in LIST_FIELDS:
            if name in self.field_names:
                view = self._sim.field(name, True)
                if name in state:
                    view[...] = np.asarray(state[name])
                else:
                    # A state written without a kept list (an older checkpoint, or list_reuse
                    # off): the next search builds one.
                    view[...] = np.nan
        self._sim.set_clock(float(state["time"]), int(state["step_count"]), float(state["initial_dt"]))
        if "buffer_velocity" in state and self.buffer_velocity is not None:
            self.set_buffer_velocity(float(state["buffer_velocity"]))
        if "wall_density_mean" in self.field_names:
            if "wall_density_mean" not in state:
                raise ValueError("state lacks 'wall_density_mean' (the bed's running mean density)")
            self._sim.field("wall_density_mean", True)[...] = np.asarray(state["wall_density_mean"])
        if self.config.sps_lagged and "sps_stress" in self.field_names:
            if "sps_stress" not in state:
                raise ValueError("state lacks 'sps_stress' (turbulence.stress_update = 'lagged' "
                                 "carries the SPS stress between evaluations); it was written "
                                 "by a run with the current stress update")
            self._sim.field("sps_stress", True)[...] = np.asarray(state["sps_stress"])
            if "eddy_viscosity_lagged" in self.field_names:
                if "eddy_viscosity_lagged" not in state:
                    raise ValueError("state lacks 'eddy_viscosity_lagged' (turbulence.sps_form = "
                                     "'eddy_laplacian' with the lagged stress carries nu_t between "
                                     "evaluations); it was written by a run with the stress form")
                self._sim.field("eddy_viscosity_lagged", True)[...] = np.asarray(
                    state["eddy_viscosity_lagged"])
        if self._sim.has_wall_function:
            if "wall_function" not in state:
                raise ValueError("state lacks 'wall_function' (the wall function's filtered "
                                 "reference velocities)")
            self._sim.set_wall_function_state([float(u) for u in np.asarray(state["wall_function"])])
        self._sim.evaluate_rates_now()

    def wall_function_nodes(self) -> dict[str, np.ndarray] | None:
        """Per wall-function node: ``x`` [m], filtered reference ``velocity`` [m/s],
        ``friction_velocity`` u_tau [m/s] and bed ``stress`` [Pa]; None without one."""
        d = self._sim.wall_function_nodes()
        return None if d is None else {k: np.asarray(v) for k, v in d.items()}

    @property
    def buffer_velocity(self) -> float | None:
        """U_buf of the inflow/outflow buffers [m/s], as the engine holds it; None without
        buffers. (The engine's Config keeps the value the run started with.)"""
        u = self._sim.buffer_velocity
        return None if u is None else float(u)

    def set_buffer_velocity(self, u: float) -> None:
        """Change U_buf between steps (buffers mode only)."""
        u = float(u)
        if not self.config.buffers:
            raise ValueError("set_buffer_velocity: this simulation has no buffers")
        if not np.isfinite(u):
            raise ValueError(f"U_buf must be finite, got {u}")
        self._sim.set_buffer_velocity(u)

    def shear_stress_flux(self, y_edges: np.ndarray, x_window: tuple[float, float]) -> np.ndarray:
        """tau/rho0 [m²/s²] transmitted by the pair forces across each plane y = y_edges[k],
        over the streamwise window (the stress the discrete momentum equation sees)."""
        x0, x1 = float(x_window[0]), float(x_window[1])
        if not x1 > x0:
            raise ValueError("x_window must have x1 > x0")
        f = np.asarray(self._sim.shear_flux([float(e) for e in y_edges], x0, x1))
        return f / ((x1 - x0) * self.config.rho0)

    # -- introspection -------------------------------------------------------------------
    @property
    def stages(self) -> list[str]:
        """The per-step stages the case resolved to, in execution order."""
        return list(self._sim.stage_names())

    @property
    def combination(self) -> str:
        """The precompiled pair loop in use: kernel/diffusion/viscosity/pressure_form."""
        return str(self._sim.combination())

    def counters(self) -> dict[str, dict[str, float]]:
        """Per stage and per pair term: calls, pair evaluations and seconds."""
        return dict(self._sim.counters())

    def reset_counters(self) -> None:
        self._sim.reset_counters()

    def params(self) -> dict[str, Any]:
        return config_dict(self.config)

    @property
    def adaptive_threads(self) -> bool:
        """The run-time thread count (on by default): each step runs on at most the
        :func:`set_threads` count, on fewer while that is measured to be faster, as when
        another process holds a core. Results are bitwise the same either way; off, every
        step runs on the full count."""
        return bool(self._sim.adaptive_threads)

    @adaptive_threads.setter
    def adaptive_threads(self, on: bool) -> None:
        if not isinstance(on, (bool, np.bool_)):
            raise ValueError(f"adaptive_threads = {on!r}: must be true or false")
        self._sim.adaptive_threads = bool(on)

    @property
    def list_builds(self) -> int:
        """Searches that sorted the particles and built the neighbour list, since this
        simulation was made. With ``list_reuse`` (the default) the list is kept from step to
        step while no particle has moved more than half its skin (``list_skin`` h) since it was
        built; without it every step builds one."""
        return int(self._sim.list_builds)

    def thread_use(self) -> dict[str, Any]:
        """What the run-time thread count did: ``steps_at`` (steps run at each team size,
        index = threads), ``probes``, ``switches`` (probes kept) and ``others`` (the other
        processes' load over the last window, in cores; -1 where unknown)."""
        return dict(self._sim.thread_use())
