"""Tests of sphflume.theory against the numbers printed in physics.md.

Expected values are copied from the specification (sections 7, 8, 10, 11 and
11.1) or computed by hand in the comments; none are produced by the module
under test.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from scipy.integrate import quad


def _load_theory() -> ModuleType:
    try:
        import sphflume.theory as mod

        return mod
    except (ImportError, OSError):
        path = Path(__file__).parent.parent / "python" / "sphflume" / "theory.py"
        spec = importlib.util.spec_from_file_location("sphflume_theory_by_path", path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        return mod


theory = _load_theory()

KAPPA = 0.41
# Validation case H50s2ks10(2) (physics.md §11).
H_V, S_V, KS_V, DP_V = 0.05, 0.002, 0.01, 0.002


def _close_to_printed(value: float, printed: str) -> bool:
    """True if ``value`` rounds to ``printed`` (within half its last digit)."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    half = 0.5 * 10.0 ** (-decimals)
    return abs(value - float(printed)) <= half * (1.0 + 1e-9)


# ---------------------------------------------------------------------------
# physics.md §11.1, copied verbatim (columns: ks, H, s, u*, Re*, regime, B,
# U no offset, U 0.25ks offset, u(y=H), Fr, dp with 0.25ks<dp)
# ---------------------------------------------------------------------------
TABLE_11_1 = """
| 5e-05 | 0.05 | 0.001 | 0.0221 | 1.1 | smooth | 5.75 | 0.447 | 0.447 | 0.501 | 0.64 | 2,3,4 |
| 5e-05 | 0.05 | 0.002 | 0.0313 | 1.6 | smooth | 6.62 | 0.659 | 0.659 | 0.735 | 0.94 | 2,3,4 |
| 5e-05 | 0.05 | 0.004 | 0.0443 | 2.2 | smooth | 7.49 | 0.970 | 0.970 | 1.078 | 1.38 | 2,3,4 |
| 5e-05 | 0.08 | 0.001 | 0.0280 | 1.4 | smooth | 6.34 | 0.613 | 0.614 | 0.682 | 0.69 | 2,3,4 |
| 5e-05 | 0.08 | 0.002 | 0.0396 | 2.0 | smooth | 7.21 | 0.902 | 0.902 | 0.999 | 1.02 | 2,3,4 |
| 5e-05 | 0.08 | 0.004 | 0.0560 | 2.8 | smooth | 8.08 | 1.324 | 1.324 | 1.461 | 1.49 | 2,3,4 |
| 5e-05 | 0.1 | 0.001 | 0.0313 | 1.6 | smooth | 6.62 | 0.712 | 0.712 | 0.788 | 0.72 | 2,3,4 |
| 5e-05 | 0.1 | 0.002 | 0.0443 | 2.2 | smooth | 7.49 | 1.045 | 1.045 | 1.153 | 1.05 | 2,3,4 |
| 5e-05 | 0.1 | 0.004 | 0.0626 | 3.1 | smooth | 8.35 | 1.532 | 1.532 | 1.685 | 1.55 | 2,3,4 |
| 0.001 | 0.05 | 0.001 | 0.0221 | 22.1 | transition | 9.23 | 0.362 | 0.363 | 0.416 | 0.52 | 2,3,4 |
| 0.001 | 0.05 | 0.002 | 0.0313 | 31.3 | transition | 9.00 | 0.504 | 0.507 | 0.581 | 0.72 | 2,3,4 |
| 0.001 | 0.05 | 0.004 | 0.0443 | 44.3 | transition | 8.81 | 0.705 | 0.708 | 0.813 | 1.01 | 2,3,4 |
| 0.001 | 0.08 | 0.001 | 0.0280 | 28.0 | transition | 9.07 | 0.485 | 0.487 | 0.554 | 0.55 | 2,3,4 |
| 0.001 | 0.08 | 0.002 | 0.0396 | 39.6 | transition | 8.87 | 0.678 | 0.680 | 0.775 | 0.77 | 2,3,4 |
| 0.001 | 0.08 | 0.004 | 0.0560 | 56.0 | transition | 8.71 | 0.950 | 0.953 | 1.087 | 1.07 | 2,3,4 |
| 0.001 | 0.1 | 0.001 | 0.0313 | 31.3 | transition | 9.00 | 0.557 | 0.559 | 0.634 | 0.56 | 2,3,4 |
| 0.001 | 0.1 | 0.002 | 0.0443 | 44.3 | transition | 8.81 | 0.780 | 0.782 | 0.888 | 0.79 | 2,3,4 |
| 0.001 | 0.1 | 0.004 | 0.0626 | 62.6 | transition | 8.67 | 1.094 | 1.097 | 1.247 | 1.10 | 2,3,4 |
| 0.002 | 0.05 | 0.001 | 0.0221 | 44.3 | transition | 8.81 | 0.315 | 0.318 | 0.369 | 0.45 | 2,3,4 |
| 0.002 | 0.05 | 0.002 | 0.0313 | 62.6 | transition | 8.67 | 0.441 | 0.445 | 0.517 | 0.63 | 2,3,4 |
| 0.002 | 0.05 | 0.004 | 0.0443 | 88.6 | rough | 8.50 | 0.616 | 0.622 | 0.724 | 0.88 | 2,3,4 |
| 0.002 | 0.08 | 0.001 | 0.0280 | 56.0 | transition | 8.71 | 0.428 | 0.430 | 0.496 | 0.48 | 2,3,4 |
| 0.002 | 0.08 | 0.002 | 0.0396 | 79.2 | rough | 8.50 | 0.597 | 0.600 | 0.693 | 0.67 | 2,3,4 |
| 0.002 | 0.08 | 0.004 | 0.0560 | 112.1 | rough | 8.50 | 0.844 | 0.849 | 0.980 | 0.95 | 2,3,4 |
| 0.002 | 0.1 | 0.001 | 0.0313 | 62.6 | transition | 8.67 | 0.494 | 0.496 | 0.570 | 0.50 | 2,3,4 |
| 0.002 | 0.1 | 0.002 | 0.0443 | 88.6 | rough | 8.50 | 0.691 | 0.695 | 0.799 | 0.70 | 2,3,4 |
| 0.002 | 0.1 | 0.004 | 0.0626 | 125.3 | rough | 8.50 | 0.977 | 0.982 | 1.130 | 0.99 | 2,3,4 |
| 0.01 | 0.05 | 0.001 | 0.0221 | 221.5 | rough | 8.50 | 0.221 | 0.232 | 0.275 | 0.32 | 3,4 |
| 0.01 | 0.05 | 0.002 | 0.0313 | 313.2 | rough | 8.50 | 0.313 | 0.328 | 0.389 | 0.45 | 3,4 |
| 0.01 | 0.05 | 0.004 | 0.0443 | 442.9 | rough | 8.50 | 0.442 | 0.464 | 0.550 | 0.63 | 3,4 |
| 0.01 | 0.08 | 0.001 | 0.0280 | 280.1 | rough | 8.50 | 0.312 | 0.321 | 0.380 | 0.35 | 3,4 |
| 0.01 | 0.08 | 0.002 | 0.0396 | 396.2 | rough | 8.50 | 0.441 | 0.455 | 0.538 | 0.50 | 3,4 |
| 0.01 | 0.08 | 0.004 | 0.0560 | 560.3 | rough | 8.50 | 0.624 | 0.643 | 0.760 | 0.70 | 3,4 |
| 0.01 | 0.1 | 0.001 | 0.0313 | 313.2 | rough | 8.50 | 0.366 | 0.375 | 0.442 | 0.37 | 3,4 |
| 0.01 | 0.1 | 0.002 | 0.0443 | 442.9 | rough | 8.50 | 0.517 | 0.530 | 0.625 | 0.52 | 3,4 |
| 0.01 | 0.1 | 0.004 | 0.0626 | 626.4 | rough | 8.50 | 0.731 | 0.749 | 0.884 | 0.74 | 3,4 |
"""

TABLE_ROWS = [
    [c.strip() for c in line.strip().strip("|").split("|")]
    for line in TABLE_11_1.strip().splitlines()
]
# The spec table abbreviates "transitional" as "transition".
REGIME_LABEL = {"smooth": "smooth", "transition": "transitional", "rough": "rough"}


def test_table_has_36_rows() -> None:
    assert len(TABLE_ROWS) == 36
    assert len(theory.conditions_table()) == 36


@pytest.mark.parametrize("row", TABLE_ROWS, ids=lambda r: f"ks{r[0]}-H{r[1]}-s{r[2]}")
def test_table_11_1_row_individual_functions(row: list[str]) -> None:
    ks, H, s = float(row[0]), float(row[1]), float(row[2])
    u_star = theory.friction_velocity(H, s)
    re_star = theory.roughness_reynolds(H, s, ks)
    assert _close_to_printed(u_star, row[3]), (u_star, row[3])
    assert _close_to_printed(re_star, row[4]), (re_star, row[4])
    assert theory.regime(re_star) == REGIME_LABEL[row[5]]
    assert _close_to_printed(theory.log_law_constant(re_star), row[6])
    assert _close_to_printed(theory.depth_mean_velocity(H, s, ks), row[7])
    assert _close_to_printed(theory.depth_mean_velocity(H, s, ks, offset=True), row[8])
    assert _close_to_printed(theory.log_law(H, H, s, ks), row[9])
    assert _close_to_printed(theory.froude_number(H, s, ks), row[10])


@pytest.mark.parametrize("index", range(36))
def test_conditions_table_row(index: int) -> None:
    row = TABLE_ROWS[index]
    got = theory.conditions_table()[index]
    assert got["ks"] == float(row[0])
    assert got["H"] == float(row[1])
    assert got["s"] == float(row[2])
    for key, col in [
        ("u_star", 3),
        ("re_star", 4),
        ("B", 6),
        ("U", 7),
        ("U_offset", 8),
        ("u_surface", 9),
        ("Fr", 10),
    ]:
        assert _close_to_printed(got[key], row[col]), (key, got[key], row[col])
    assert got["regime"] == REGIME_LABEL[row[5]]
    assert got["dp_small_scale"] == [int(x) for x in row[11].split(",")]


# ---------------------------------------------------------------------------
# physics.md §11: validation case
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("offset", "wake", "expected"),
    [
        (False, 0.0, 0.3128),
        (True, 0.0, 0.3281),
        (False, 0.2, 0.3281),
        (True, 0.2, 0.3434),
    ],
)
def test_buffer_velocity_variants(offset: bool, wake: float, expected: float) -> None:
    U = theory.depth_mean_velocity(H_V, S_V, KS_V, offset=offset, wake=wake)
    assert abs(U - expected) <= 0.5e-4


def test_buffer_velocity_matches_paper_within_0p3_percent() -> None:
    U = theory.depth_mean_velocity(H_V, S_V, KS_V)
    assert abs(U / 0.312 - 1.0) < 0.003


def test_validation_case_scales() -> None:
    # §8 table: u* = 0.03132 m/s, Re* = 313.2 (rough); §11: Fr = 0.45, bulk Re ~ 1.56e4.
    assert abs(theory.friction_velocity(H_V, S_V) - 0.03132) <= 0.5e-5
    re_star = theory.roughness_reynolds(H_V, S_V, KS_V)
    assert abs(re_star - 313.2) <= 0.05
    assert theory.regime(re_star) == "rough"
    assert abs(theory.froude_number(H_V, S_V, KS_V) - 0.45) <= 0.005
    U = theory.depth_mean_velocity(H_V, S_V, KS_V)
    assert abs(U * H_V / 1e-6 - 1.56e4) <= 0.005e4


def test_validation_case_profile_points() -> None:
    # §11: log-law u(H/5) = 0.266 m/s and u(H) = 0.389 m/s.
    assert abs(theory.log_law(H_V / 5, H_V, S_V, KS_V) - 0.266) <= 0.5e-3
    assert abs(theory.log_law(H_V, H_V, S_V, KS_V) - 0.389) <= 0.5e-3


def test_log_law_hand_values() -> None:
    # u* = sqrt(9.81*0.05*0.002) = 0.03132092; at y = ks: u = u* * 8.5 = 0.266228.
    assert abs(theory.log_law(KS_V, H_V, S_V, KS_V) - 0.266228) < 1e-6
    # offset on, y = 0 (numerical bed): u = u* (ln(0.25)/0.41 + 8.5) = 0.160325.
    assert abs(theory.log_law(0.0, H_V, S_V, KS_V, offset=True) - 0.160325) < 1e-6
    # wake Pi = 0.2 at the surface adds u* 2*0.2/0.41 = 0.0305570.
    u_plain = theory.log_law(H_V, H_V, S_V, KS_V)
    u_wake = theory.log_law(H_V, H_V, S_V, KS_V, wake=0.2)
    assert abs((u_wake - u_plain) - 0.0305570) < 1e-6
    # wake at mid-depth: sin^2(pi/4) = 1/2 -> adds u* 0.2/0.41 = 0.0152785.
    u_plain = theory.log_law(H_V / 2, H_V, S_V, KS_V)
    u_wake = theory.log_law(H_V / 2, H_V, S_V, KS_V, wake=0.2)
    assert abs((u_wake - u_plain) - 0.0152785) < 1e-6


def test_log_law_vectorised() -> None:
    y = np.array([0.01, 0.05])
    u = theory.log_law(y, H_V, S_V, KS_V)
    assert isinstance(u, np.ndarray) and u.shape == (2,)
    assert np.allclose(u, [0.266228, 0.389177], atol=1e-6)


def test_smooth_branch_close_to_smooth_wall_law() -> None:
    # §7: on the smooth branch u/u* differs from (1/kappa) ln y+ + 5.5 by
    # 0.061 ln ks+ (the 2.5 vs 1/kappa mismatch), < 0.1 on the grid.
    for H, s, ks in [(0.05, 0.001, 5e-5), (0.1, 0.004, 5e-5)]:
        u_star = math.sqrt(9.81 * H * s)
        ks_plus = u_star * ks / 1e-6
        for y in (0.2 * H, 0.5 * H, H):
            u_plus = theory.log_law(y, H, s, ks) / u_star
            reference = math.log(y * u_star / 1e-6) / KAPPA + 5.5
            diff = u_plus - reference
            assert abs(diff - (2.5 - 1 / KAPPA) * math.log(ks_plus)) < 1e-9
            assert abs(diff) < 0.1


# ---------------------------------------------------------------------------
# physics.md §7: B(Re*) and regimes
# ---------------------------------------------------------------------------
def test_log_law_constant_published_values() -> None:
    assert abs(theory.log_law_constant(70.0) - 8.638) <= 0.5e-3
    assert abs(theory.log_law_constant(5.0) - 9.198) <= 0.5e-3  # B(5+)
    assert theory.log_law_constant(70.0 + 1e-9) == 8.5
    assert theory.log_law_constant(1000.0) == 8.5
    assert theory.log_law_constant(1.0) == 5.5  # 5.5 + 2.5 ln 1


def test_log_law_constant_left_of_five() -> None:
    # §7 prints B(5-) = 9.523. By hand 5.5 + 2.5 ln 5 = 9.52359, which rounds to
    # 9.524: the spec's 9.523 is truncated, not rounded. Check the exact value
    # and that it is within 1e-3 of the printed figure.
    b = theory.log_law_constant(5.0 - 1e-12)
    assert abs(b - 9.523595) < 1e-6
    assert abs(b - 9.523) < 1e-3
    jump = b - theory.log_law_constant(5.0)
    assert abs(jump - 0.33) <= 0.005


def test_log_law_constant_vectorised() -> None:
    B = theory.log_law_constant(np.array([1.0, 5.0, 70.0, 313.2]))
    assert isinstance(B, np.ndarray) and B.shape == (4,)
    assert np.allclose(B, [5.5, 9.198, 8.638, 8.5], atol=0.5e-3)


@pytest.mark.parametrize(
    ("re_star", "label"),
    [
        (0.5, "smooth"),
        (4.999, "smooth"),
        (5.0, "transitional"),
        (70.0, "transitional"),
        (70.001, "rough"),
        (313.2, "rough"),
    ],
)
def test_regime_boundaries(re_star: float, label: str) -> None:
    assert theory.regime(re_star) == label


def test_regime_array() -> None:
    labels = theory.regime(np.array([1.0, 30.0, 100.0]))
    assert list(labels) == ["smooth", "transitional", "rough"]


def test_grid_regime_counts() -> None:
    # §11: the 108-case factorial (36 conditions x 3 dp) splits 27 smooth +
    # 39 transitional + 42 rough, i.e. 9 + 13 + 14 conditions.
    regimes = [row["regime"] for row in theory.conditions_table()]
    assert regimes.count("smooth") * 3 == 27
    assert regimes.count("transitional") * 3 == 39
    assert regimes.count("rough") * 3 == 42


# ---------------------------------------------------------------------------
# physics.md §10: depth mean against quadrature
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("H", "s", "ks"),
    [(0.05, 0.002, 0.01), (0.08, 0.001, 0.001), (0.1, 0.004, 5e-5), (0.05, 0.001, 0.002)],
)
@pytest.mark.parametrize("offset", [False, True])
@pytest.mark.parametrize("wake", [0.0, 0.2])
def test_depth_mean_against_quadrature(
    H: float, s: float, ks: float, offset: bool, wake: float
) -> None:
    def u(y: float) -> float:
        return float(theory.log_law(y, H, s, ks, offset=offset, wake=wake))

    # QUADPACK's qags never evaluates the end points, so the integrable
    # ln(y) singularity at y = 0 (no offset) is handled.
    integral, _ = quad(u, 0.0, H, epsabs=1e-13, epsrel=1e-11, limit=200)
    U = theory.depth_mean_velocity(H, s, ks, offset=offset, wake=wake)
    assert abs(U - integral / H) < 1e-8 * abs(U)


# ---------------------------------------------------------------------------
# physics.md §5.2 / §10: mixing length, eddy viscosity, shear stress
# ---------------------------------------------------------------------------
def test_mixing_length_reduces_to_eq9() -> None:
    # Pi = 0: l_m = kappa y sqrt(1 - y/H). y = 0.01, H = 0.05: 0.41*0.01*sqrt(0.8).
    assert abs(theory.mixing_length(0.01, 0.05) - 0.00366715) < 1e-8
    y = np.linspace(0.001, 0.049, 17)
    lm = theory.mixing_length(y, 0.05, Pi=0.0)
    assert np.allclose(lm, 0.41 * y * np.sqrt(1.0 - y / 0.05), rtol=1e-12, atol=0)
    # maximum at xi = 2/3: l_m/H = 0.41 (2/3) sqrt(1/3) = 0.157809
    assert abs(theory.mixing_length(0.1 * 2 / 3, 0.1) / 0.1 - 0.157809) < 1e-6


def test_mixing_length_with_wake_hand_value() -> None:
    # xi = 0.5, Pi = 0.2: 0.41*0.5*sqrt(0.5) / (1 + pi*0.2*0.5*1) = 0.1103039
    assert abs(theory.mixing_length(0.025, 0.05, Pi=0.2) / 0.05 - 0.1103039) < 1e-6


def test_mixing_length_limits() -> None:
    H = 0.05
    assert theory.mixing_length(0.0, H) == 0.0
    assert theory.mixing_length(H, H) == 0.0
    assert theory.mixing_length(1.5 * H, H) == 0.0
    assert theory.mixing_length(-0.01, H) == 0.0
    lm = theory.mixing_length(np.array([-0.01, 0.0, H, 2 * H]), H, Pi=0.2)
    assert np.array_equal(lm, np.zeros(4))


@pytest.mark.parametrize("Pi", [0.0, 0.1, 0.2])
def test_mixing_length_consistent_with_log_wake_law(Pi: float) -> None:
    # tau/rho = l_m^2 (du/dy)^2 must equal u*^2 (1 - xi) (§5.2 derivation),
    # with du/dy from central differences of the log-wake law (no offset).
    H, s, ks = 0.05, 0.002, 0.01
    u_star2 = 9.81 * H * s
    dy = 1e-7
    for xi in (0.05, 0.2, 0.4, 0.6, 0.8, 0.95):
        y = xi * H
        dudy = (
            theory.log_law(y + dy, H, s, ks, wake=Pi) - theory.log_law(y - dy, H, s, ks, wake=Pi)
        ) / (2 * dy)
        lm = theory.mixing_length(y, H, Pi=Pi)
        assert abs(lm**2 * dudy**2 / (u_star2 * (1 - xi)) - 1.0) < 1e-6
        nut = theory.eddy_viscosity(y, H, s, Pi=Pi)
        assert abs(nut * dudy / (u_star2 * (1 - xi)) - 1.0) < 1e-6
        assert abs(nut / (lm**2 * dudy) - 1.0) < 1e-6


def test_eddy_viscosity_hand_values() -> None:
    # Pi = 0, xi = 0.5: nu_t = u* H 0.41 * 0.25 = 0.03132092*0.05*0.1025 = 1.605197e-4
    assert abs(theory.eddy_viscosity(0.025, H_V, S_V) - 1.605197e-4) < 1e-9
    # Pi = 0.2, xi = 0.5: divided by 1 + 0.1 pi = 1.3141593 -> 1.221463e-4
    assert abs(theory.eddy_viscosity(0.025, H_V, S_V, Pi=0.2) - 1.221463e-4) < 1e-9
    nut = theory.eddy_viscosity(np.array([-0.01, 0.0, H_V, 0.08]), H_V, S_V)
    assert np.array_equal(nut, np.zeros(4))


def test_total_shear_stress() -> None:
    # bed value g H s = 9.81e-4 m^2/s^2; linear to zero at y = H, zero above.
    assert abs(theory.total_shear_stress(0.0, H_V, S_V) - 9.81e-4) < 1e-12
    assert abs(theory.total_shear_stress(0.025, H_V, S_V) - 4.905e-4) < 1e-12
    assert abs(theory.total_shear_stress(0.04, H_V, S_V) - 1.962e-4) < 1e-12
    tau = theory.total_shear_stress(np.array([H_V, 0.06, 1.0]), H_V, S_V)
    assert np.array_equal(tau, np.zeros(3))


# ---------------------------------------------------------------------------
# physics.md §10: turbulence intensities
# ---------------------------------------------------------------------------
def test_turbulence_intensities_coefficients() -> None:
    u_star = math.sqrt(9.81 * H_V * S_V)
    ti = theory.turbulence_intensities(0.0, H_V, S_V)
    assert set(ti) == {"u", "v", "w", "k"}
    assert abs(ti["u"] / u_star - 2.30) < 1e-5
    assert abs(ti["v"] / u_star - 1.27) < 1e-5
    assert abs(ti["w"] / u_star - 1.63) < 1e-5
    assert abs(ti["k"] / u_star**2 - 4.78) < 1e-5
    # at xi = 0.5: u'/u* = 2.30 e^-0.5 = 1.395021, k/u*^2 = 4.78 e^-1 = 1.758464
    ti = theory.turbulence_intensities(0.025, H_V, S_V)
    assert abs(ti["u"] / u_star - 1.395021) < 1e-6
    assert abs(ti["k"] / u_star**2 - 1.758464) < 1e-6


def test_turbulence_kinetic_energy_is_half_sum_of_squares() -> None:
    # 0.5 (2.30^2 + 1.27^2 + 1.63^2) = 4.7799, i.e. the 4.78 coefficient.
    y = np.linspace(0.005, 0.045, 9)
    ti = theory.turbulence_intensities(y, H_V, S_V)
    k_sum = 0.5 * (ti["u"] ** 2 + ti["v"] ** 2 + ti["w"] ** 2)
    assert np.allclose(k_sum / ti["k"], 4.7799 / 4.78, rtol=1e-9)


def test_turbulence_near_wall_damping() -> None:
    u_star = math.sqrt(9.81 * H_V * S_V)
    # y+ = 10 -> y = 10 nu / u*; Gamma = 1 - e^-1 = 0.6321206.
    y = 10 * 1e-6 / u_star
    xi = y / H_V
    expected = 2.30 * math.exp(-xi) * 0.6321206 + 0.3 * 10 * 0.3678794
    ti = theory.turbulence_intensities(y, H_V, S_V, near_wall_damping=True)
    assert abs(ti["u"] / u_star - expected) < 1e-6
    # v, w, k are not damped.
    assert abs(ti["v"] / u_star - 1.27 * math.exp(-xi)) < 1e-6
    # far from the wall (y+ ~ 1566) the damping is negligible.
    far = theory.turbulence_intensities(H_V, H_V, S_V, near_wall_damping=True)
    assert abs(far["u"] / u_star - 2.30 * math.exp(-1.0)) < 1e-9
    # at the wall it vanishes.
    assert theory.turbulence_intensities(0.0, H_V, S_V, near_wall_damping=True)["u"] == 0.0


# ---------------------------------------------------------------------------
# physics.md §8: EPR-MOGA ghost velocity (unverified)
# ---------------------------------------------------------------------------
def test_epr_eq19_validation_case_and_warning() -> None:
    with pytest.warns(theory.UnverifiedFormulaWarning, match="unverified") as record:
        ug = theory.epr_ghost_velocity(H_V, S_V, KS_V, DP_V)
    text = str(record[0].message)
    assert "2.23" in text and "0.025" in text
    assert issubclass(theory.UnverifiedFormulaWarning, UserWarning)
    # §8: 11.205 + 69.317 - 9.227 = 71.30 -> u_g = 71.30 * 0.03132 = +2.23 m/s
    assert abs(ug / 0.0313209 - 71.30) <= 0.005
    assert abs(ug - 2.23) <= 0.005
    # ... and it does not reproduce the paper's u_g = -0.025 m/s (u*_g = -0.798).
    assert abs(ug - (-0.025)) > 2.0


def test_epr_warns_on_every_call() -> None:
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        for _ in range(3):
            theory.epr_ghost_velocity(H_V, S_V, KS_V, DP_V)
    hits = [w for w in record if issubclass(w.category, theory.UnverifiedFormulaWarning)]
    assert len(hits) == 3


def test_epr_ranges_over_grid() -> None:
    # §8: across the 36-condition grid (x dp in {2, 3, 4} mm) the OCR'd formulas
    # give u*_g in 9.7-16.8 (eq. 17, smooth), 24-1395 (eq. 18), 13-1005 (eq. 19).
    ranges: dict[str, list[float]] = {"smooth": [], "transitional": [], "rough": []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", theory.UnverifiedFormulaWarning)
        for row in theory.conditions_table():
            for dp in (0.002, 0.003, 0.004):
                ug = theory.epr_ghost_velocity(row["H"], row["s"], row["ks"], dp)
                u_star = math.sqrt(9.81 * row["H"] * row["s"])
                ranges[row["regime"]].append(ug / u_star)
    expected = {"smooth": ("9.7", "16.8"), "transitional": ("24", "1395"), "rough": ("13", "1005")}
    for name, (lo, hi) in expected.items():
        assert _close_to_printed(min(ranges[name]), lo), (name, min(ranges[name]))
        assert _close_to_printed(max(ranges[name]), hi), (name, max(ranges[name]))


# ---------------------------------------------------------------------------
# physics.md §10: zonal mean relative error
# ---------------------------------------------------------------------------
def test_mre_zones_synthetic_profile() -> None:
    H = 0.1
    y = np.array([0.005, 0.01, 0.015, 0.02, 0.05, 0.08, 0.085, 0.09, 0.095])
    # y/H:      0.05  0.10  0.15  0.20  0.50  0.80  0.85  0.90  0.95
    u_th = np.array([0.2, 0.25, 0.3, 0.32, 0.4, 0.45, 0.46, 0.47, 0.48])
    rel = np.array([0.10, -0.10, 0.04, 0.01, -0.03, 0.02, 0.005, np.nan, -0.015])
    u_sim = u_th * (1.0 + rel)
    mre = theory.mean_relative_error_by_zone(y, u_sim, u_th, H)
    # inner: (0.10 + 0.10 + 0.04)/3 = 0.08; main (0.2 and 0.8 included, although
    # 0.02/0.1 and 0.08/0.1 round to just below 0.2 and 0.8 in floating point):
    # (0.01 + 0.03 + 0.02)/3 = 0.02; surface, NaN dropped: (0.005 + 0.015)/2 = 0.01
    assert set(mre) == {"inner", "main", "surface"}
    assert abs(mre["inner"] - 0.08) < 1e-12
    assert abs(mre["main"] - 0.02) < 1e-12
    assert abs(mre["surface"] - 0.01) < 1e-12


def test_mre_empty_zone_is_nan() -> None:
    y = np.array([0.03, 0.04, 0.09])
    u_sim = np.array([1.0, 1.0, np.nan])
    mre = theory.mean_relative_error_by_zone(y, u_sim, np.ones(3) * 0.5, 0.1)
    assert math.isnan(mre["inner"])
    assert abs(mre["main"] - 1.0) < 1e-12
    assert math.isnan(mre["surface"])  # its only point is NaN


def test_mre_against_log_law_profile() -> None:
    # A profile 1 % above the validation log law has MRE 0.01 in every zone.
    y = np.linspace(0.001, H_V, 50)
    u_th = theory.log_law(y, H_V, S_V, KS_V, offset=True)
    mre = theory.mean_relative_error_by_zone(y, 1.01 * u_th, u_th, H_V)
    for value in mre.values():
        assert abs(value - 0.01) < 1e-12


# ---------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------
def test_log_law_rejects_y_at_or_below_origin() -> None:
    with pytest.raises(ValueError):
        theory.log_law(0.0, H_V, S_V, KS_V)
    with pytest.raises(ValueError):
        theory.log_law(np.array([0.01, -0.001]), H_V, S_V, KS_V)
    with pytest.raises(ValueError):
        theory.log_law(-0.25 * KS_V, H_V, S_V, KS_V, offset=True)
    with pytest.raises(ValueError):
        theory.log_law(-0.003, H_V, S_V, KS_V, offset=True)
    # just above the reference bed is fine with the offset
    assert np.isfinite(theory.log_law(-0.0024, H_V, S_V, KS_V, offset=True))


@pytest.mark.parametrize(
    "call",
    [
        lambda: theory.friction_velocity(-0.05, 0.002),
        lambda: theory.friction_velocity(0.05, -0.002),
        lambda: theory.roughness_reynolds(0.05, 0.002, 0.0),
        lambda: theory.roughness_reynolds(0.05, 0.002, 0.01, nu=0.0),
        lambda: theory.log_law_constant(0.0),
        lambda: theory.log_law_constant(np.array([10.0, -1.0])),
        lambda: theory.regime(-1.0),
        lambda: theory.regime(float("nan")),
        lambda: theory.log_law(0.01, H_V, S_V, -0.01),
        lambda: theory.log_law(0.01, H_V, S_V, KS_V, wake=-0.1),
        lambda: theory.depth_mean_velocity(0.0, S_V, KS_V),
        lambda: theory.mixing_length(0.01, 0.0),
        lambda: theory.mixing_length(0.01, H_V, Pi=-1.0),
        lambda: theory.mean_relative_error_by_zone([0.01], [1.0], [0.0], H_V),
        lambda: theory.mean_relative_error_by_zone([0.01], [1.0], [1.0], -1.0),
    ],
)
def test_value_errors(call: object) -> None:
    with pytest.raises(ValueError):
        call()  # type: ignore[operator]


def test_scalar_in_float_out() -> None:
    assert isinstance(theory.friction_velocity(H_V, S_V), float)
    assert isinstance(theory.log_law(0.02, H_V, S_V, KS_V), float)
    assert isinstance(theory.mixing_length(0.02, H_V), float)
    assert isinstance(theory.regime(313.2), str)
    assert isinstance(theory.friction_velocity(np.array([0.05, 0.1]), S_V), np.ndarray)
