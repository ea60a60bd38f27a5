"""Physics of the basic scenes at coarse resolution: hydrostatics and Poiseuille flow."""

from __future__ import annotations

import numpy as np

import sphflume
from sphflume.scenes import poiseuille_profile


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


def test_poiseuille_reaches_steady_parabola() -> None:
    # Morris, Fox & Zhu (1997): L = 1 mm, nu = 1e-6 m^2/s, F = 2e-4 m/s^2, 30 particles across.
    scene = sphflume.poiseuille_channel(width=1e-3, n_across=30)
    meta = scene.meta
    sim = sphflume.Simulation.from_scene(scene)
    # The slowest viscous mode decays like exp(-pi^2 nu t / L^2): 5e-5 of u_max after 1 s.
    sim.advance(1.0)
    f = sim.is_fluid
    y = sim.field("position")[f][:, 1]
    u = sim.field("velocity")[f][:, 0]
    u_theory = poiseuille_profile(y, meta["width"], meta["body_force"], meta["nu"])
    l2 = np.sqrt(np.mean((u - u_theory) ** 2)) / meta["u_max"]
    assert l2 < 0.02, f"L2 error {l2:.4f} of u_max"
    # And it is steady: 0.2 s later the profile has not moved by more than 0.1 % of u_max.
    before = u[np.argsort(sim.field("id")[f])].copy()
    sim.advance(1.2)
    f = sim.is_fluid
    after = sim.field("velocity")[f][np.argsort(sim.field("id")[f]), 0]
    assert np.abs(after - before).max() < 1e-3 * meta["u_max"]
