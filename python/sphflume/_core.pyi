"""Type stubs of the C++ engine (pybind11 module ``sphflume._core``)."""

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
openmp: bool

def max_threads() -> int: ...
def set_num_threads(n: int) -> None: ...
def supported_combinations() -> list[str]: ...

class Config:
    kernel: str
    h: float
    dp: float
    rho0: float
    c0: float
    gamma: float
    nu0: float
    gravity: list[float]
    diffusion: str
    delta: float
    viscosity: str
    alpha: float
    turbulence: str
    cs: float
    ci: float
    sps_dl: float
    kappa: float
    coles_pi: float
    depth: float
    bed_y: float
    log_offset: float
    pressure_form: str
    wall_pressure: str
    no_slip: str
    clamp_wall_density: bool
    sps_lagged: bool
    sps_form: str
    wall_average_time: float
    wall_force: bool
    integrator: str
    cfl: float
    fixed_dt: float
    eta2_factor: float
    min_parallel_particles: int
    list_skin: float
    list_reuse: bool
    periodic_x: bool
    x_min: float
    x_max: float
    buffers: bool
    buffer_width: float
    buffer_velocity: float
    buffer_bed_hold: float
    buffer_profile: list[float]
    bed: str
    roughness: float
    wall_function_height: float
    wall_function_band: float
    wall_function_spacing: float
    wall_function_filter: float
    wall_function_offset: float
    wall_function_form: str
    wall_function_response: float
    def __init__(self) -> None: ...
    @staticmethod
    def keys() -> list[str]: ...
    @staticmethod
    def choices() -> dict[str, list[str]]: ...
    def validate(self) -> None: ...
    def combination(self) -> str: ...

class Simulation:
    def __init__(
        self,
        config: Config,
        position: ArrayLike,
        velocity: ArrayLike,
        density: ArrayLike,
        mass: ArrayLike,
        kind: ArrayLike,
        wall_velocity: ArrayLike | None = None,
    ) -> None: ...
    def step(self, n: int = 1) -> None: ...
    def advance(self, until: float, max_steps: int = -1) -> int: ...
    def evaluate_rates_now(self) -> None: ...
    def field(self, name: str, writable: bool = False) -> NDArray[Any]: ...
    def field_names(self) -> list[str]: ...
    def field_info(self) -> dict[str, Any]: ...
    @property
    def time(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def initial_dt(self) -> float: ...
    @property
    def step_count(self) -> int: ...
    @property
    def size(self) -> int: ...
    def set_clock(self, time: float, steps: int, dt0: float) -> None: ...
    def stable_dt(self) -> float: ...
    def set_buffer_velocity(self, u: float) -> None: ...
    @property
    def buffer_velocity(self) -> float | None: ...
    @property
    def list_refreshes(self) -> int: ...
    @property
    def list_builds(self) -> int: ...
    adaptive_threads: bool
    def thread_use(self) -> dict[str, Any]: ...
    def shear_flux(self, edges: Sequence[float], x_lo: float, x_hi: float) -> NDArray[np.float64]: ...
    @property
    def has_wall_function(self) -> bool: ...
    def wall_function_state(self) -> list[float]: ...
    def set_wall_function_state(self, state: Sequence[float]) -> None: ...
    def wall_function_nodes(self) -> dict[str, list[float]] | None: ...
    def stage_names(self) -> list[str]: ...
    def combination(self) -> str: ...
    def reset_counters(self) -> None: ...
    def counters(self) -> dict[str, dict[str, float]]: ...
