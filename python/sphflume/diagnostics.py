"""Run-time health checks: cheap, every few steps (numpy on the engine's zero-copy views).

A failed check names the step, the time, what failed and the worst particles (id and
position), so that a blown-up run is stopped with one clear message instead of running on
with NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Limits:
    rho0: float = 1000.0
    density_band: float = 0.05  # |rho/rho0 - 1| allowed
    bed_y: float | None = 0.0  # fluid below bed_y - bed_tolerance is inside the bed
    bed_tolerance: float = 0.0
    x_range: tuple[float, float] | None = None  # allowed fluid x
    y_max: float | None = None  # allowed fluid y (spray above this means blow-up)
    dt_collapse: float = 0.1  # dt below this fraction of the initial dt
    # Largest fluid speed of the weakly compressible range (c0 / 3, Mach 1/3: the density
    # error grows as Mach^2, 11 % there); None: not checked.
    u_max: float | None = None
    worst: int = 5


@dataclass(frozen=True)
class Failure:
    step: int
    time: float
    what: str
    ids: list[int]
    positions: list[tuple[float, float]]

    def detail(self) -> str:
        """What failed and the worst particles."""
        parts = ", ".join(f"id {i} at ({x:.5g}, {y:.5g})" for i, (x, y) in zip(self.ids, self.positions))
        return self.what + (f"; worst particles: {parts}" if parts else "")

    def message(self) -> str:
        return f"run stopped at step {self.step}, t = {self.time:.6g} s: {self.detail()}"


def check(sim: Any, limits: Limits) -> Failure | None:
    f = sim.is_fluid
    pos = sim.field("position")[f]
    vel = sim.field("velocity")[f]
    rho = sim.field("density")[f]
    ids = sim.field("id")[f]

    def fail(what: str, badness: np.ndarray) -> Failure:
        order = np.argsort(-badness)[: limits.worst]
        order = order[badness[order] > 0]
        return Failure(sim.step_count, sim.time, what, [int(ids[i]) for i in order],
                       [(float(pos[i, 0]), float(pos[i, 1])) for i in order])

    # Which fields went non-finite, velocity first: a NaN born in the rates reaches the
    # velocity, then the position one step later (where the neighbour search refuses it).
    nonfinite = {"velocity": ~np.isfinite(vel).all(axis=1), "position": ~np.isfinite(pos).all(axis=1),
                 "density": ~np.isfinite(rho)}
    bad = nonfinite["velocity"] | nonfinite["position"] | nonfinite["density"]
    if bad.any():
        fields = ", ".join(f"{name} of {int(m.sum())}" for name, m in nonfinite.items() if m.any())
        acc = sim.field("acceleration")[f]
        origin = ("; their accelerations are non-finite too (the pair forces diverged)"
                  if not np.isfinite(acc[bad]).all() else "")
        wall_rho = sim.field("density")[~f]
        if not np.isfinite(wall_rho).all():
            origin += f"; {int((~np.isfinite(wall_rho)).sum())} bed particles have a non-finite density"
        return fail(f"{int(bad.sum())} fluid particles have non-finite values ({fields}){origin}",
                    bad.astype(float))
    if limits.u_max is not None:
        speed = np.hypot(vel[:, 0], vel[:, 1])
        if speed.max() > limits.u_max:
            return fail(f"the flow left the weakly compressible range: fluid speed up to "
                        f"{speed.max():.4g} m/s > c0/3 = {limits.u_max:.4g} m/s "
                        f"({int((speed > limits.u_max).sum())} particles)", speed - limits.u_max)
    dev = np.abs(rho / limits.rho0 - 1)
    if dev.max() > limits.density_band:
        return fail(f"density outside rho0 (1 +- {limits.density_band:g}): |rho/rho0 - 1| up to "
                    f"{dev.max():.4f} ({int((dev > limits.density_band).sum())} particles)",
                    dev - limits.density_band)
    if limits.bed_y is not None:
        depth_in = (limits.bed_y - limits.bed_tolerance) - pos[:, 1]
        if depth_in.max() > 0:
            return fail(f"{int((depth_in > 0).sum())} fluid particles inside or below the bed "
                        f"(y < {limits.bed_y - limits.bed_tolerance:.4g} m)", depth_in)
    if limits.x_range is not None:
        out = np.maximum(limits.x_range[0] - pos[:, 0], pos[:, 0] - limits.x_range[1])
        if out.max() > 0:
            return fail(f"{int((out > 0).sum())} fluid particles left the domain in x "
                        f"[{limits.x_range[0]:.4g}, {limits.x_range[1]:.4g}] m", out)
    if limits.y_max is not None:
        out = pos[:, 1] - limits.y_max
        if out.max() > 0:
            return fail(f"{int((out > 0).sum())} fluid particles above y = {limits.y_max:.4g} m",
                        out)
    dt0 = sim.initial_dt
    if dt0 > 0 and sim.dt < limits.dt_collapse * dt0:
        speed = np.hypot(vel[:, 0], vel[:, 1])
        return fail(f"time step collapsed to {sim.dt:.3e} s, below {limits.dt_collapse:g} of its "
                    f"initial {dt0:.3e} s", speed)
    return None
