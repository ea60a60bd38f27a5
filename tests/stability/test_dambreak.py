"""Dam break against Martin & Moyce (1952): stability, conservation and the surge front.

A column a = 0.1 m wide and 2a high (n² = 2) collapses in a tank 4a long and runs into the
far wall at T = t sqrt(2 g / a) ~ 3. Checked at every sample (dT = 0.01, about 10 steps):

* no NaN; exact particle count and total mass; no fluid particle through the bed or a wall;
* density. While the surge runs along the bed the flow is slow compared with c0 = 10 sqrt(2gH):
  |rho/rho0 - 1| ~ M² + gH/c0² ~ 1 %, so +-3 % must hold. The impact on the far wall is
  different: a front hitting a wall at speed U raises the pressure by the acoustic (water
  hammer) value rho0 c0 U, i.e. |rho/rho0 - 1| ~ U/c0, first order in the Mach number. It is
  bounded by the Ritter front speed U_R = 2 sqrt(gH) (U_R/c0 = 0.14), and it does exceed 3 %:
  measured 5-7 % for a/dp = 20 and 40, halving when c0 is doubled (acoustic scaling). So the
  +-3 % bound applies up to the impact and the acoustic bound U_R/c0 after it.
* the front reaches the far wall (within h of it);
* the front Z/a over 0.5 <= T <= 2.5 against the digitised experiment, shifted by +0.175 in T
  for the gate opening (simulation at T against experiment at T + 0.175). Tolerance 6 % at
  each experimental point: typical WCSPH agreement once the time origin is matched is about
  5 % (validation README) and the digitisation adds +-2-3 % on both axes, sqrt(5² + 3²) ~ 6.
  Measured: 1.5 % (a = 2.25 in) / 2.6 % (Lethe) at a/dp = 20, 5.1 % / 5.7 % at a/dp = 40.
  The front is not converged: it speeds up as dp falls (less artificial viscosity and wall
  friction), 6.8 % / 7.5 % ahead at a/dp = 80, always largest at the earliest points where
  the gate matters most (benchmarks/results/dambreak_martin_moyce.md). Without the shift the
  simulation leads the experiment by 8-17 %; the test checks that it leads.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphflume.dambreak import (
    GATE_SHIFT_T,
    compare_with_martin_moyce,
    dam_break,
    run_dam_break,
    surge_front,
)
from sphflume.scenes import FLUID, RHO0, WALL, lattice

A = 0.1            # column width a [m]; height 2a
T_END = 3.4        # past the impact on the far wall (T ~ 3)
DENSITY_TOL = 0.03
FRONT_TOL = 0.06


def _check_dam_break(n_across: int, **overrides: object) -> None:
    scene = dam_break(column_width=A, column_height=2 * A, dp=A / n_across)
    meta = scene.meta
    g, H, c0, L, h = meta["g"], meta["column_height"], meta["c0"], meta["tank_length"], meta["h"]
    r = run_dam_break(scene, T_END, dT=0.01, **overrides)
    T, Z = r["T"], r["Z_over_a"]

    assert not r["nan"].any(), f"NaN at T = {T[r['nan'] > 0][0]:.2f}"
    assert np.all(r["n"] == len(scene.kind)) and np.all(r["n_fluid"] == scene.n_fluid)
    assert np.all(r["mass"] == np.sort(scene.mass)[::-1].sum())
    # Inside the tank: the inner walls are x = 0, x = L and the bed y = 0.
    assert r["x_min"].min() > 0.0, f"fluid behind the back wall: x = {r['x_min'].min():.5f}"
    assert r["x_max"].max() < L, f"fluid through the far wall: x = {r['x_max'].max():.5f}"
    assert r["y_min"].min() > 0.0, f"fluid through the bed: y = {r['y_min'].min():.5f}"

    hit = np.flatnonzero(L - h <= Z * A)
    assert hit.size, f"the surge never reached the far wall: max Z/a = {Z.max():.3f}"
    before = slice(0, hit[0])
    dev_before = max(RHO0 - r["rho_min"][before].min(), r["rho_max"][before].max() - RHO0) / RHO0
    assert dev_before <= DENSITY_TOL, (
        f"density off rho0 by {dev_before:.2%} before the impact (T < {T[hit[0]]:.2f})")
    acoustic = 2.0 * math.sqrt(g * H) / c0
    dev = max(RHO0 - r["rho_min"].min(), r["rho_max"].max() - RHO0) / RHO0
    assert dev <= acoustic, f"density off rho0 by {dev:.2%} > U_R/c0 = {acoustic:.2%}"

    for series in ("a2p25in", "lethe"):
        c = compare_with_martin_moyce(T, Z, shift=GATE_SHIFT_T, T_range=(0.5, 2.5), series=series)
        assert c["rel"].size >= 3
        assert c["max"] <= FRONT_TOL, (
            f"{series}: front off Martin & Moyce by {np.round(c['rel'], 3)} at T = "
            f"{np.round(c['T_sim'], 2)} (shift {GATE_SHIFT_T})")
        unshifted = compare_with_martin_moyce(T, Z, shift=0.0, T_range=(0.5, 2.5), series=series)
        assert np.all(unshifted["rel"] > 0), "without the gate the front should lead"


def test_dam_break_coarse() -> None:
    _check_dam_break(20)  # 800 fluid particles, ~3.4e3 steps


@pytest.mark.slow
def test_dam_break_fine() -> None:
    # 3200 fluid + 1938 wall particles, 6.7e3 steps. Serial: just above the engine's
    # threading threshold (5000), 2 threads took 280 s on the busy 2-core test machine and
    # 1 thread 50 s; results do not depend on it. (sphflume.set_threads(1) would set the
    # engine's thread count for the whole process.)
    _check_dam_break(40, min_parallel_particles=1_000_000)


def test_surge_front_ignores_spray() -> None:
    dp, h = 0.01, 0.015
    block = lattice(0.0, 0.2, 0.0, 0.1, dp)
    spray = np.array([[0.5, 0.05], [0.51, 0.05]])  # a pair: 1 neighbour each
    pos = np.vstack([block, spray, [[0.9, 0.0]]])
    kind = np.concatenate([np.full(len(block) + 2, FLUID), [WALL]])
    assert surge_front(pos, kind, h) == pytest.approx(0.2 - dp / 2)
    assert surge_front(pos, kind, h, x_wall=-0.1, offset=dp / 2) == pytest.approx(0.3)
    assert surge_front(pos, kind, h, min_neighbours=1) == pytest.approx(0.51)
