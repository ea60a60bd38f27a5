"""The water and the discharge of a buffered flume: the two knobs of a laboratory flume.

* ``flume.level_window``: the water topped up once so that the gauges read H (:class:`LevelHook`).
* ``flume.buffer_control = "discharge"``: the buffers carry the unit discharge U_buf H at
  whatever depth they hold (:class:`DischargeHook`).

The level.

Why. The buffered flume recycles its particles: the water in it is fixed at the fill, H over
the whole length. The flow leaving the inflow buffer as a plug develops over the first
20-30 H, and that stretch holds more water than the normal depth (its surface is higher:
the momentum flux grows as the boundary layer does, and its bed stress is above rho g H s).
With the volume fixed, the rest of the flume sits below H. Measured on H50s2ks10(3), 50 H,
the wall function's bed, 16 s (benchmarks/results/long_flume_50H_dp3_wall_function_16s.md):
the surface falls from 50.46 mm at 2.5 H to 49.84 at 37.5 H, the gauges at 25-40 H read
-0.24 to -0.41 % of H, steady from 10 s. A longer run does not change it, and U_buf cannot:
it sets the discharge, not the water in the flume (lowering it to level the gauges slowed
the whole test section, README: Reproduction). A laboratory flume sets its level with a
tailgate and a sump; the numerical one needs the water added.

What. Over ``[t0, t1]`` the hook averages the mean depth of the gauges, d. At t1 it adds the
missing water, H / d - 1 of it, in proportion to the depth where the water is: every fluid
particle's height above the bed and its mass are scaled by f = H / d (each column deepens by
(f - 1) times its depth, each particle's volume m / rho by f, as the spacing does), and its
pressure is scaled by f with the density from the equation of state, so that a hydrostatic
column stays hydrostatic. The velocity is kept. The particle count is unchanged, so the
run's state, checkpoints and exact restart are as before. With the backwater length of
these flows, H (1 - Fr^2) / (3 s), more than 100 H, the surface of a 50 H flume does not
relax to a normal depth by itself: the uniform raise stays where it was put.

The discharge. The buffers force u = U_buf, so they pass U_buf h_b, h_b the depth they hold,
not U_buf H. And h_b is not H: the outflow buffer slows the fast upper rows of the arriving
flow to U_buf, and the water piles up in it. Measured on the same flume with the water
topped up and the buffers forcing U_buf (benchmarks/results/
long_flume_50H_dp3_discharge_level.md, its second run): h_b = 51.1 mm over the two buffers
at 20 s, the test section carrying 16.25e-3 m^2/s at
49.99 mm against U_buf H = 15.94e-3 (its depth mean 0.325 m/s against the periodic flume's
0.3187 at depth H); the surface falls along the whole flume at 1.4e-4 (friction above the
drive) and the gauges spread over 0.1 mm. With ``buffer_control = "discharge"`` the
buffers' velocity is set at every sample to U_buf H / h_b, h_b the fluid volume m / rho per
unit length in a strip over both buffers (across the seam, the volume gauge of
:func:`sphflume.probes.free_surface_elevation`), low-pass filtered over
``flume.buffer_discharge_filter`` s against the particle-count noise of a strip 6 dp wide
(its default and why: sphflume.case); with a velocity shape f in the buffers
(flume.buffer_profile), U_buf H over the strip's int_0^h_b f dy. U_buf of the case is then
the depth-mean velocity of the flow the flume is to carry at depth H (the periodic
flume's, or the log law's). With both, the gauges of that flume read H within 0.08 %
(README: The buffered flume's level).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from sphflume import probes

if TYPE_CHECKING:
    from sphflume.case import Case
    from sphflume.simulation import Simulation


class Sample(Protocol):
    """What the hooks read of the runner's sample (sphflume.runner.Sample; not imported:
    the runner imports this module)."""

    time: float
    gauges: np.ndarray
    snapshot: dict[str, np.ndarray]

#: Slack on the window's ends, so that a sample due at t = t1 is not missed by rounding.
_SLACK = 1e-9


def top_up(sim: Simulation, factor: float) -> None:
    """Scale every fluid particle's height above the bed (``config.bed_y``), its mass and its
    pressure by ``factor`` (density from the equation of state), then evaluate the rates
    again. The buffers and the bed they hold are reset to the hydrostatic state of depth H
    at every step anyway; the free bed keeps its state (an acoustic transient of order
    g (factor - 1) H / c0, tests/test_level.py)."""
    if not (math.isfinite(factor) and 0.5 < factor < 2.0):
        raise ValueError(f"top-up factor {factor!r}: must be finite and within (0.5, 2)")
    cfg = sim.config
    bed_y = cfg.bed_y
    fluid = sim.is_fluid
    pos = sim.field("position")
    pos[fluid, 1] = bed_y + (pos[fluid, 1] - bed_y) * factor
    sim.field("mass")[fluid] *= factor
    p = sim.field("pressure")
    p[fluid] *= factor
    stiffness = cfg.rho0 * cfg.c0 ** 2 / cfg.gamma  # Tait's B
    sim.field("density")[fluid] = cfg.rho0 * (1.0 + p[fluid] / stiffness) ** (1.0 / cfg.gamma)
    sim._sim.evaluate_rates_now()


class LevelHook:
    """Sample hook of ``flume.level_window``: the gauges' mean depth averaged over
    [t0, t1], the water topped up at the first sample at or after t1 (:func:`top_up`)."""

    name = "level"

    def __init__(self, case: Case,
                 on_top_up: Callable[[Simulation, float], None] | None = None) -> None:
        t0, t1 = case.flume.level_window
        # Told of the top-up: the discharge control's filtered depth (DischargeHook.rescale).
        self.on_top_up = on_top_up
        self.t0, self.t1 = float(t0), float(t1)
        self.H = case.flow.H
        self.depth_sum = 0.0
        self.samples = 0
        self.factor = math.nan  # set once applied
        self.time = math.nan
        self.gauge_mean = math.nan

    @property
    def applied(self) -> bool:
        return math.isfinite(self.factor)

    def on_sample(self, sim: Simulation, sample: Sample) -> None:
        if self.applied or sample.time < self.t0 - _SLACK:
            return
        if sample.time < self.t1 - _SLACK:
            g = np.asarray(sample.gauges, dtype=float)
            if g.size and np.isfinite(g).all():
                self.depth_sum += float(g.mean())
                self.samples += 1
            return
        if self.samples == 0:
            raise RuntimeError(f"flume.level_window = [{self.t0:g}, {self.t1:g}] s: no gauge "
                               "sample in the window to level the flume by")
        self.gauge_mean = self.depth_sum / self.samples
        self.factor = self.H / self.gauge_mean
        self.time = sample.time
        top_up(sim, self.factor)
        if self.on_top_up is not None:
            self.on_top_up(sim, self.factor)

    def lines(self) -> list[str]:
        if not self.applied:
            return []
        return [f"level: at t = {self.time:.3f} s the gauges' mean over {self.t0:g}-{self.t1:g} s "
                f"read {self.gauge_mean * 1e3:.3f} mm ({(self.gauge_mean / self.H - 1) * 100:+.3f} "
                f"% of H); the water was topped up by {(self.factor - 1) * 100:.3f} %"]

    def results(self) -> dict[str, float]:
        return {"level_factor": self.factor, "level_gauge_mean": self.gauge_mean,
                "level_time": self.time}

    def state(self) -> dict[str, Any]:
        return {"depth_sum": self.depth_sum, "samples": self.samples, "factor": self.factor,
                "time": self.time, "gauge_mean": self.gauge_mean}

    def load_state(self, state: dict[str, Any]) -> None:
        self.depth_sum = float(state["depth_sum"])
        self.samples = int(state["samples"])
        self.factor = float(state["factor"])
        self.time = float(state["time"])
        self.gauge_mean = float(state["gauge_mean"])


class DischargeHook:
    """Sample hook of ``flume.buffer_control = "discharge"``: the buffers' velocity set at
    every sample to U_buf H / h_b, h_b the buffers' depth filtered over
    ``flume.buffer_discharge_filter`` s (module docstring)."""

    name = "discharge"

    def __init__(self, case: Case, scene: Any) -> None:
        fl = case.flume
        self.unit_velocity = float(scene.meta["buffer_velocity"])  # "auto" resolved
        self.H = case.flow.H
        dp = case.numerics.dp
        self.width = 2 * fl.buffer_width_dp * dp
        self.length = float(scene.meta["length"])
        self.h = float(scene.params["h"])
        self.rho0 = float(scene.meta["rho0"])
        self.filter = fl.buffer_discharge_filter
        # The buffers' velocity shape f (None: the plug), sampled over 0..H as the engine
        # interpolates it: the buffers pass U_buf times the strip's int_0^h f dy, their
        # "shaped depth", the depth itself for the plug. It is summed over the particles (a
        # midpoint sum over the rows), not integrated from the shape: for the log-law shape
        # at dp = 5 mm the two differ by 1 % (the lowest row, where f ~ ln y).
        shape = scene.params.get("buffer_profile")
        self.shape = (np.asarray(shape, dtype=float) if shape is not None and len(shape) > 1
                      else None)
        self.depth = math.nan  # filtered buffers' depth [m]
        self.shaped_depth = math.nan  # filtered int_0^h f dy [m]
        self.last_time = math.nan

    def buffer_depths(self, snapshot: dict[str, np.ndarray]) -> tuple[float, float]:
        """The strip's depth h_b and its shaped depth int_0^h_b f dy [m] (the same for the
        plug); the snapshot's positions are above the numerical bed y = 0."""
        pos, mass, rho = snapshot["position"], snapshot["mass"], snapshot["density"]

        def gauge(weight: np.ndarray | None) -> float:
            return float(probes.free_surface_elevation(
                pos, mass, [0.0], self.h, self.rho0, density=rho, width=self.width,
                period=self.length, weight=weight)[0])

        d = gauge(None)
        if self.shape is None:
            return d, d
        return d, gauge(np.interp(pos[:, 1], np.linspace(0.0, self.H, self.shape.size),
                                  self.shape))

    def on_sample(self, sim: Simulation, sample: Sample) -> None:
        d, q = self.buffer_depths(sample.snapshot)
        if not (math.isfinite(d) and 0.5 * self.H < d < 2 * self.H):
            raise RuntimeError(f"flume.buffer_control = discharge: the buffers hold "
                               f"{d * 1e3:.4g} mm of water at t = {sample.time:.4g} s, not "
                               f"within a factor 2 of H = {self.H * 1e3:g} mm")
        if not (math.isfinite(q) and q > 0):
            raise RuntimeError(f"flume.buffer_control = discharge: the buffers' shaped depth "
                               f"(int f dy over their water) is {q!r} m at t = "
                               f"{sample.time:.4g} s")
        if math.isnan(self.depth):
            self.depth, self.shaped_depth = d, q
        else:
            w = 1.0 - math.exp(-(sample.time - self.last_time) / self.filter)
            self.depth += w * (d - self.depth)
            self.shaped_depth += w * (q - self.shaped_depth)
        self.last_time = sample.time
        sim.set_buffer_velocity(self.velocity())

    def velocity(self) -> float:
        """U_buf H / the filtered shaped depth: U_buf H / h_b for the plug."""
        return self.unit_velocity * self.H / self.shaped_depth

    def rescale(self, sim: Simulation, factor: float) -> None:
        """The water was topped up by ``factor`` (LevelHook): the buffers' depth with it at
        once, not over the filter's time, and U_buf from it."""
        self.depth *= factor
        self.shaped_depth *= factor  # the heights scale with the volumes: about f for a shape
        sim.set_buffer_velocity(self.velocity())

    def results(self) -> dict[str, float]:
        return {"buffer_depth": self.depth, "buffer_shaped_depth": self.shaped_depth,
                "buffer_discharge": self.unit_velocity * self.H}

    def lines(self, sim: Simulation) -> list[str]:
        return [f"buffer control: discharge {self.unit_velocity * self.H * 1e3:.4f} l/s per m; "
                f"the buffers' depth {self.depth * 1e3:.3f} mm ({(self.depth / self.H - 1) * 100:+.2f} "
                f"% of H), U_buf at the end {sim.buffer_velocity:.4f} m/s"]

    def state(self) -> dict[str, Any]:
        return {"depth": self.depth, "shaped_depth": self.shaped_depth,
                "last_time": self.last_time}

    def load_state(self, state: dict[str, Any]) -> None:
        self.depth = float(state["depth"])
        # checkpoints written before the shaped depth existed: the plug's, the depth
        self.shaped_depth = float(state.get("shaped_depth", state["depth"]))
        self.last_time = float(state["last_time"])
