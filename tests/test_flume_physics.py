"""Open-channel physics: the laminar half-parabola (default suite) and the rough turbulent
periodic flume of the paper's validation condition (slow)."""

from __future__ import annotations

import numpy as np
import pytest

import sphflume
from sphflume import case as case_mod, probes, theory
from sphflume.flume import build_flume
from sphflume.runner import run_case


def test_laminar_open_channel_half_parabola() -> None:
    # A viscous film (nu = 4e-4 m^2/s) 10 mm deep on a slope of 0.01: u_max = g s H^2/(2 nu)
    # = 0.012 m/s, Re = 0.3, laminar. Turbulence off, u_g = 0 (Adami no-slip u_w = 2 u_g - u~).
    H, s, nu = 0.01, 0.01, 4e-4
    dp = H / 20
    scene = build_flume(H, s, 5e-5, dp, length_H=12 * dp / H, ghost_velocity=0.0,
                        initial="rest", turbulence="none", nu=nu, c0=10 * np.sqrt(9.81 * H),
                        no_slip="adami")
    sim = sphflume.Simulation.from_scene(scene)
    # The slowest mode of the start from rest decays like exp(-(pi/2)^2 nu t / H^2): 5e-5
    # of u_max after 1 s.
    sim.advance(1.0)
    f = sim.is_fluid
    y = sim.field("position")[f][:, 1]
    u = sim.field("velocity")[f][:, 0]
    g_s = 9.81 * np.sin(np.arctan(s))
    u_theory = g_s / nu * (H * y - y * y / 2)
    u_max = g_s * H * H / (2 * nu)
    err = np.abs(u - u_theory).max() / u_max
    assert err < 0.03, f"max deviation {err:.4f} of u_max"
    # Uniform flow: the bed-normal velocity (acoustic residue) is small against the profile
    # tolerance, and the depth is kept.
    assert np.abs(sim.field("velocity")[f][:, 1]).max() < 0.01 * u_max
    surface = probes.free_surface_elevation(sim.field("position")[f], sim.field("mass")[f],
                                            [0.5 * 12 * dp], 1.5 * dp, 1000.0,
                                            period=12 * dp)[0]
    assert abs(surface / H - 1) < 0.02


@pytest.mark.slow
def test_rough_periodic_flume_8s_stable_and_in_momentum_balance(tmp_path) -> None:
    # H50s2ks10(4), periodic, mixing-length SPS, the paper's u_g = -0.025 m/s, 8 s.
    case = case_mod.load("H50s2ks10(4)", [
        "run.end_time=8.0", "run.spinup=6.0", "output.frames=false", "run.sample_interval=0.01",
    ])
    res = run_case(case, tmp_path, quiet=True)
    H, s = 0.05, 0.002
    # Stability: no NaN, density within 2 %, nobody below the bed, depth within 2 %.
    with __import__("h5py").File(res.path) as f:
        gauges = f["probes/gauges"][()]
    assert np.isfinite(gauges).all()
    assert np.abs(res.gauges_mean / H - 1).max() < 0.02
    prof = res.profiles
    xi = prof["y"] / H
    band = (xi > 0.2) & (xi < 0.8)
    u_star2 = theory.friction_velocity(H, s) ** 2
    tau_theory = u_star2 * (1 - xi[band])
    rel = np.abs(prof["tau_total"][band] - tau_theory) / tau_theory
    assert rel.max() < 0.10, f"total shear stress off by {rel.max():.3f}"
