"""Probes on synthetic particle fields with a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from sphflume import probes, theory


def _block(depth: float, length: float, dp: float) -> np.ndarray:
    xs = (np.arange(round(length / dp)) + 0.5) * dp
    ys = (np.arange(round(depth / dp)) + 0.5) * dp
    X, Y = np.meshgrid(xs, ys)
    return np.column_stack([X.ravel(), Y.ravel()])


@pytest.mark.parametrize("depth", [0.05, 0.0437])
def test_free_surface_of_a_flat_block(depth: float) -> None:
    dp = 0.002
    pos = _block(depth, 0.1, dp)
    depth = pos[:, 1].max() + dp / 2
    mass = np.full(len(pos), 1000.0 * dp * dp)
    gx = [0.02, 0.05, 0.0813]
    elev = probes.free_surface_elevation(pos, mass, gx, 1.5 * dp, 1000.0, period=0.1)
    # The cells of a lattice tile each strip: the volume gauge is exact to rounding.
    assert np.abs(elev - depth).max() < 1e-12
    # The half-mass point of a lattice surface lies within a tenth of a spacing of it.
    elev = probes.free_surface_elevation(pos, mass, gx, 1.5 * dp, 1000.0, period=0.1,
                                         method="threshold")
    assert np.abs(elev - depth).max() < 0.1 * dp


def test_free_surface_follows_a_step() -> None:
    dp = 0.002
    pos = _block(0.04, 0.1, dp)
    pos = pos[~((pos[:, 0] > 0.05) & (pos[:, 1] > 0.03))]  # right half is 30 mm deep
    mass = np.full(len(pos), 1000.0 * dp * dp)
    elev = probes.free_surface_elevation(pos, mass, [0.02, 0.08], 1.5 * dp, 1000.0)
    assert elev == pytest.approx([0.04, 0.03], abs=1e-12)
    elev = probes.free_surface_elevation(pos, mass, [0.02, 0.08], 1.5 * dp, 1000.0,
                                         method="threshold")
    assert elev == pytest.approx([0.04, 0.03], abs=0.1 * dp)


def _flume_column(H: float, L: float, dp: float, c0: float, rng, amplitude: float):
    """The flume's fluid lattice (dp streamwise, H/round(H/dp) bed-normal) with hydrostatic
    densities and m = rho V, each particle moved by up to ``amplitude`` dp in x and y: the
    fluid volume sum(m/rho) is L H exactly, whatever the disorder."""
    dy = H / round(H / dp)
    xs = (np.arange(round(L / dp)) + 0.5) * dp
    ys = (np.arange(round(H / dy)) + 0.5) * dy
    X, Y = np.meshgrid(xs, ys)
    pos = np.column_stack([X.ravel(), Y.ravel()])
    rho = 1000.0 * (1 + 1000.0 * 9.81 * (H - pos[:, 1]) / (c0 * c0 * 1000.0 / 7)) ** (1 / 7)
    mass = rho * dp * dy
    pos = pos + amplitude * dp * rng.uniform(-1, 1, pos.shape)
    return pos, mass, rho


@pytest.mark.parametrize("dp", [0.004, 0.003, 0.002])
def test_volume_gauge_of_a_still_disordered_column(dp: float) -> None:
    # The validation flume's column (H = 50 mm, 4 H periodic, c0 = 7 m/s: densities 1 %
    # above rho0 at the bed), dy = 4.17 mm against dx = 4 mm at dp = 4 mm.
    H, h = 0.05, 1.5 * dp
    width = dp * round(4 * h / dp)
    L = width * round(0.2 / width)  # a whole number of strips (and of columns)
    rng = np.random.default_rng(7)
    # On the lattice every gauge reads H to rounding, at any phase of the strip.
    pos, mass, rho = _flume_column(H, L, dp, 7.0, rng, 0.0)
    gx = rng.uniform(0, L, 12)
    elev = probes.free_surface_elevation(pos, mass, gx, h, 1000.0, density=rho, width=width,
                                         period=L)
    assert np.abs(elev / H - 1).max() < 1e-12
    # Disordered by up to 0.3 dp: strips that tile the period hold all the fluid, so their
    # mean is the exact depth; each strip is off by the cells that cross its edges, with a
    # standard deviation sqrt(2 n_rows / 3) 0.3 dp dy / width of H (0.9 % at dp = 4 mm,
    # 0.5 % at 2 mm), and the errors have zero mean.
    errors = []
    for _ in range(20):
        pos, mass, rho = _flume_column(H, L, dp, 7.0, rng, 0.3)
        phase = rng.uniform(0, width)
        gx = phase + width * np.arange(round(L / width))
        elev = probes.free_surface_elevation(pos, mass, gx, h, 1000.0, density=rho,
                                             width=width, period=L)
        assert abs(elev.mean() / H - 1) < 1e-12
        errors.append(elev / H - 1)
    errors = np.concatenate(errors)
    n_rows = round(H / (H / round(H / dp)))
    sd = np.sqrt(2 * n_rows / 3) * 0.3 * dp * (H / n_rows) / width / H
    assert errors.std() == pytest.approx(sd, rel=0.25)
    # Without the densities (m/rho0) the volume is the column's mass over rho0: 0.5 % more.
    elev = probes.free_surface_elevation(pos, mass, gx, h, 1000.0, width=width, period=L)
    assert elev.mean() / H - 1 == pytest.approx(float(np.mean(rho / 1000.0 - 1)), rel=0.05)


def test_volume_gauge_checks_its_input() -> None:
    pos = _block(0.01, 0.02, 0.002)
    mass = np.full(len(pos), 4e-3)
    with pytest.raises(ValueError, match="width"):
        probes.free_surface_elevation(pos, mass, [0.01], 0.003, 1000.0, width=0.0)
    with pytest.raises(ValueError, match="method"):
        probes.free_surface_elevation(pos, mass, [0.01], 0.003, 1000.0, method="mass")
    assert np.isnan(probes.free_surface_elevation(pos, mass, [0.5], 0.003, 1000.0)).all()


def test_profile_of_a_known_shear_flow() -> None:
    rng = np.random.default_rng(1)
    H, dp = 0.05, 0.0025
    acc = probes.ProfileAccumulator(np.arange(0, H + dp / 2, dp))
    a, b = 2.0, 0.003  # u = a y + fluctuations with <u'v'> = -b
    for _ in range(200):
        pos = np.column_stack([rng.uniform(0, 0.2, 4000), rng.uniform(0, H, 4000)])
        z1, z2 = rng.standard_normal((2, 4000))
        up = np.sqrt(b) * z1
        vp = -np.sqrt(b) * z1 * 0.5 + np.sqrt(b) * 0.5 * z2  # cov(u', v') = -b/2
        vel = np.column_stack([a * pos[:, 1] + up, vp])
        acc.add(pos, vel, tau_sps_xy=np.full(4000, 1e-4))
    p = acc.profiles(nu=1e-6)
    # Mean of a y over each bin is a y_mid; standard error ~ sqrt(b/N) = 2e-4.
    assert np.abs(p["u"] - a * p["y"]).max() < 1.5e-3
    assert np.abs(p["tau_resolved"] - b / 2).max() < 2e-4
    assert p["tau_sps"] == pytest.approx(np.full(len(p["y"]), 1e-4))
    # nu du/dy of a noisy mean profile: its bin-to-bin noise averages out over the depth.
    assert np.mean(p["tau_viscous"]) == pytest.approx(1e-6 * a, rel=0.02)
    assert p["tau_total"] == pytest.approx(b / 2 + 1e-4 + 2e-6, abs=2.5e-4)


def test_x_window_and_bins() -> None:
    acc = probes.ProfileAccumulator(np.array([0.0, 1.0, 2.0]), x_window=(1.0, 2.0))
    pos = np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [1.9, 1.2], [2.5, 1.5], [1.5, 2.5]])
    vel = np.array([[9.0, 0], [1.0, 0], [2.0, 0], [4.0, 0], [9.0, 0], [9.0, 0]])
    acc.add(pos, vel)
    assert acc.count.tolist() == [1, 2]
    assert acc.mean("u").tolist() == [1.0, 3.0]


def test_running_mean_rsd() -> None:
    series = np.ones(50)
    assert np.nanmax(probes.running_mean_rsd(series, 10)) == 0.0
    alt = np.tile([1.0, 3.0], 50)
    r = probes.running_mean_rsd(alt, 10)
    # Running mean of 1,3,1,3,...: after 2k samples it is exactly 2; after 2k+1 it is
    # 2 - 1/(2k+1). The spread shrinks as the window moves on.
    assert r[19] > r[-1] > 0
    assert r[-1] < 0.01


def test_profile_error_of_the_log_law_itself_is_zero_and_of_a_scaled_one_known() -> None:
    H, s, ks = 0.05, 0.002, 0.01
    y = np.linspace(0.001, H, 50)
    u = theory.log_law(y, H, s, ks)
    e = probes.profile_errors(y, u, H, s, ks)
    assert max(e.values()) < 1e-12
    e = probes.profile_errors(y, 1.05 * u, H, s, ks)
    assert e["main"] == pytest.approx(0.05) and e["surface"] == pytest.approx(0.05)


@pytest.mark.parametrize("turbulence", ["none", "smagorinsky"])
def test_shear_flux_of_a_uniform_shear_is_the_stress(turbulence: str) -> None:
    """Pair-force flux across planes of a periodic linear shear u = a y (no walls, uniform
    density) equals (nu0 + nu_t) a: nu_t = (C_s dp)^2 |S| with |S| = a for Smagorinsky."""
    import sphflume
    from sphflume.scenes import lattice

    dp, L, a, nu0, cs = 0.001, 0.03, 2.0, 1e-3, 0.12
    pos = lattice(0, L, 0, 0.03, dp)
    n = len(pos)
    vel = np.column_stack([a * pos[:, 1], np.zeros(n)])
    params = dict(h=1.5 * dp, dp=dp, c0=1.0, gravity=[0.0, 0.0], nu0=nu0, diffusion="none",
                  viscosity="laminar", turbulence=turbulence, cs=cs, ci=0.0, periodic_x=True,
                  x_min=0.0, x_max=L)
    sim = sphflume.Simulation(params, pos, vel, np.full(n, 1000.0), np.full(n, 1000 * dp * dp),
                              np.zeros(n, dtype=np.int64))
    edges = np.arange(0.01, 0.0201, 0.002)  # planes at least one support from the block's ends
    tau = sim.shear_stress_flux(edges, (0.0, L))
    nu_t = (cs * dp) ** 2 * a if turbulence != "none" else 0.0
    # The same on every plane (the lattice is uniform), and equal to the stress within the
    # discretisation error: lattice gradient moment (0.26 % at h = 1.5 dp) plus the eta^2 =
    # 0.01 h^2 guard in the 1/r^2 of the laminar term (2.2 % at r = dp, about 1.2 % weighted).
    assert np.ptp(tau) < 1e-12 * abs(tau.mean())
    assert tau.mean() == pytest.approx((nu0 + nu_t) * a, rel=0.02)


def test_unsteady_term_of_an_accelerating_flow() -> None:
    # u = 3 y + 0.02 t: d<u>/dt = 0.02 m/s^2 in every bin, so the momentum that goes into
    # acceleration above y is 0.02 (H - y).
    H, dy = 0.05, 0.005
    acc = probes.ProfileAccumulator(np.arange(0, H + dy / 2, dy))
    rng = np.random.default_rng(3)
    pos = np.column_stack([rng.uniform(0, 0.1, 3000), rng.uniform(0, H, 3000)])
    for t in np.linspace(0, 2, 41):
        vel = np.column_stack([3 * pos[:, 1] + 0.02 * t, np.zeros(3000)])
        acc.add(pos, vel, time=t)
    p = acc.profiles()
    assert p["dudt"] == pytest.approx(np.full(10, 0.02), rel=1e-9)
    assert p["tau_unsteady"] == pytest.approx(0.02 * (H - p["y"]), rel=1e-9)
