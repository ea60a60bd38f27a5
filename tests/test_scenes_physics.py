"""Physics of the basic scenes at coarse resolution: hydrostatics and Poiseuille flow."""

from __future__ import annotations

import numpy as np

import sphflume
from sphflume.scenes import couette_profile, poiseuille_profile


def test_still_tank_settles_to_hydrostatic() -> None:
    dp, depth, g = 0.005, 0.2, 9.81  # 40 particles over the depth
    scene = sphflume.still_tank(depth=depth, width=0.1, dp=dp)
    sim = sphflume.Simulation.from_scene(scene, wall_force=True)
    sim.advance(1.0)
    # The column keeps a slowly damped sloshing/breathing mode of about +-1 % (period about
    # 0.3 s): "settled" is the mean over 0.5 s, sampled every 0.01 s.
    pressures, heights, surfaces, bed_force = [], [], [], []
    for t in np.arange(1.01, 1.5, 0.01):
        sim.advance(t)
        f = sim.is_fluid
        order = np.argsort(sim.field("id")[f])
        pressures.append(sim.field("pressure")[f][order])
        heights.append(sim.field("position")[f][order, 1])
        surfaces.append(sim.field("position")[f][:, 1].max() + dp / 2)
        m = sim.field("mass")[f]
        bed_force.append(-(m * sim.field("wall_acceleration")[f][:, 1]).sum())
    p = np.mean(pressures, axis=0)
    y = np.mean(heights, axis=0)
    h_settled = float(np.mean(surfaces))
    p_theory = 1000.0 * g * (h_settled - y)
    interior = y < h_settled - 3 * dp  # below the kernel-truncated surface rows
    rel = np.abs(p - p_theory)[interior] / p_theory[interior]
    assert rel.max() < 0.02, f"worst interior pressure error {rel.max():.4f}"
    # Residual speed below 1 % of sqrt(gH).
    speed = np.hypot(*sim.field("velocity")[sim.is_fluid].T)
    assert speed.max() < 0.01 * np.sqrt(g * depth)
    # Force on the walls equals the weight within 2 %.
    weight = sim.field("mass")[sim.is_fluid].sum() * g
    assert abs(-np.mean(bed_force) / weight - 1.0) < 0.02
    # Depth kept: the column neither sinks into the bed nor swells.
    assert abs(h_settled - depth) < 0.01 * depth


def _channel_errors(scene, reference, scale: float, times):
    """L2 error of u(y) against ``reference(y, t)`` at each time, as a fraction of ``scale``,
    and the simulation."""
    sim = sphflume.Simulation.from_scene(scene)
    errors = []
    for t in times:
        sim.advance(t)
        f = sim.is_fluid
        y = sim.field("position")[f][:, 1]
        u = sim.field("velocity")[f][:, 0]
        errors.append(float(np.sqrt(np.mean((u - reference(y, sim.time)) ** 2)) / scale))
    return errors, sim


# Morris, Fox & Zhu (1997) compare at t = 0.0225, 0.1125, 0.225 s and steady; the slowest
# viscous mode decays like exp(-pi^2 nu t / L^2): 5e-5 of u_max after 1 s.
CHANNEL_TIMES = (0.0225, 0.1125, 0.225, 1.0)


def test_poiseuille_transient_and_steady_parabola_converge() -> None:
    # L = 1 mm, nu = 1e-6 m^2/s, F = 2e-4 m/s^2, from rest, against the series solution.
    # The laminar term's second moment and its missing eta^2 guard (viscosity.hpp) leave the
    # Adami wall extrapolation's error, second order in dp: measured 0.83 / 0.23 / 0.063 % of
    # u_max at 15 / 30 / 60 across (1.9 / 1.3 / 1.2 % with eta^2 = 0.01 h^2 and kappa = 1).
    errors, sims = {}, {}
    for n in (15, 30):
        scene = sphflume.poiseuille_channel(width=1e-3, n_across=n)
        m = scene.meta
        errors[n], sims[n] = _channel_errors(
            scene, lambda y, t, m=m: poiseuille_profile(y, m["width"], m["body_force"], m["nu"], t),
            m["u_max"], CHANNEL_TIMES)
    steady15, steady30 = errors[15][-1], errors[30][-1]
    assert max(errors[30]) < 0.003, errors[30]  # 0.08 / 0.13 / 0.18 / 0.23 % measured
    # Second order: 15 -> 30 across divides the error by 4; more than 3 is asserted.
    assert steady15 / steady30 > 3, (steady15, steady30)
    # The profile is steady: 0.2 s later it has not moved by more than 0.1 % of u_max.
    sim = sims[15]
    f = sim.is_fluid
    before = sim.field("velocity")[f][np.argsort(sim.field("id")[f]), 0].copy()
    sim.advance(1.2)
    f = sim.is_fluid
    after = sim.field("velocity")[f][np.argsort(sim.field("id")[f]), 0]
    assert np.abs(after - before).max() < 1e-3 * m["u_max"]


def test_couette_transient_and_steady_line_converge() -> None:
    # The upper wall moves at U0 = 2.5e-5 m/s from t = 0 (L = 1 mm, nu = 1e-6 m^2/s), against
    # the series solution. Measured L2 at 30 across: 0.13 / 0.05 / 0.03 / 0.012 % of U0 at the
    # four times; the start is the hardest (a thin layer at the moving wall): 0.52 % at 15
    # across, 0.13 % at 30.
    errors = {}
    for n in (15, 30):
        scene = sphflume.couette_channel(width=1e-3, n_across=n)
        m = scene.meta
        errors[n], _ = _channel_errors(
            scene, lambda y, t, m=m: couette_profile(y, m["width"], m["wall_speed"], m["nu"], t),
            m["wall_speed"], CHANNEL_TIMES)
    assert max(errors[30]) < 0.003, errors[30]
    # A linear profile is exact for the operator and the extrapolation: what is left at 1 s is
    # the acoustic residue (the slowest mode is 3e-5 of U0).
    assert errors[30][-1] < 5e-4, errors[30]
    assert errors[15][0] / errors[30][0] > 3, (errors[15][0], errors[30][0])
