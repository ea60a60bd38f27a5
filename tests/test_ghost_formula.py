"""sphflume's ghost-velocity formula: the EPR search recovers a known formula from noisy
synthetic data; the fitted file round-trips; flume.ghost_velocity = "auto" in a case."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from sphflume import case as case_mod
from sphflume import ghost_formula as gf
from sphflume import theory


def _synthetic_rows(noise: float, seed: int = 11) -> list[dict]:
    """The paper's grid (36 conditions x 3 dp, 0.25 ks < dp) with u*_g from a known formula
    of two terms, u*_g = -1 + 0.6 ln(d*p) - 0.004 (H/dp) ln(k*s), plus Gaussian noise."""
    rng = np.random.default_rng(seed)
    rows = []
    for ks in theory.GRID_KS:
        for H in theory.GRID_H:
            for s in theory.GRID_S:
                for dp in (0.002, 0.003, 0.004):
                    if 0.25 * ks >= dp:
                        continue
                    x = gf.inputs_of(H, s, ks, dp)
                    y = -1.0 + 0.6 * math.log(x["dp_star"]) - 0.004 * x["h_dp"] * math.log(x["ks_star"])
                    re = x["ks_star"]
                    rows.append({**x, "H": H, "s": s, "ks": ks, "dp": dp, "Re_star": re,
                                 "status": "done", "protocol": "synthetic", "mode": "calibrate",
                                 "u_g_over_u_star": y + noise * rng.standard_normal()})
    return rows


TRUE_TERMS = {  # canonical (outer over h_dp, ks_dp, s, d*p; unit ln direction) -> coefficient
    ((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)): 0.6,
    ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 1.0)): -0.004,
}


def _canonical(formula: dict) -> dict:
    out = {}
    for t in formula["terms"]:
        alpha, beta, scale = gf.Term.from_dict(t).canonical()
        out[(alpha, beta)] = t["coefficient"] * scale
    return out


@pytest.mark.parametrize("seed", [1, 2])
def test_epr_recovers_a_known_formula(seed):
    rows = _synthetic_rows(noise=0.01)
    fit = gf.fit_rows(rows, generations=60, seed=seed)
    chosen = fit["chosen"]
    assert chosen["n_terms"] == 2, chosen["text"]
    got = _canonical(chosen)
    assert set(got) == set(TRUE_TERMS), chosen["text"]
    for key, coef in TRUE_TERMS.items():
        assert got[key] == pytest.approx(coef, rel=0.03)
    assert chosen["intercept"] == pytest.approx(-1.0, abs=0.05)
    # the error left is the noise: RMS and LOCO within 20 % of 0.01
    assert 0.008 < chosen["rmse"] < 0.012 and 0.008 < chosen["loco_rmse"] < 0.012
    assert chosen["r2"] > 0.999
    # the Pareto front: error falls with the number of terms
    errs = [m["rmse"] for m in fit["pareto"]]
    assert errs == sorted(errs, reverse=True) and fit["pareto"][0]["n_terms"] == 0


def test_fit_table_round_trip_and_estimate(tmp_path):
    rows = _synthetic_rows(noise=0.0)
    rough = [r for r in rows if r["Re_star"] > 70]
    data = gf.fit_table(rough, generations=30, source="synthetic")
    assert set(data["regimes"]) == {"rough"}
    p = gf.write_data(data, tmp_path / "f.json")
    H, s, ks, dp = 0.05, 0.002, 0.01, 0.004
    u_g, err = gf.estimate(H, s, ks, dp, path=p)
    x = gf.inputs_of(H, s, ks, dp)
    exact = (-1 + 0.6 * math.log(x["dp_star"]) - 0.004 * x["h_dp"] * math.log(x["ks_star"]))
    assert u_g / math.sqrt(9.81 * H * s) == pytest.approx(exact, abs=1e-3)
    assert err < 1e-3 * math.sqrt(9.81 * H * s)
    with pytest.warns(theory.UnverifiedFormulaWarning):
        paper, perr = gf.estimate(0.05, 0.002, 0.01, 0.002, formula="paper")
    assert paper == pytest.approx(2.23, abs=0.01) and math.isnan(perr)  # physics.md §8


def test_nnls_solver_keeps_coefficients_non_negative():
    X = np.column_stack([np.linspace(1, 10, 40)] * len(gf.INPUTS))
    y = 1.0 - 0.5 * np.log(X[:, 0])
    t = gf.Term(tuple(0.0 for _ in gf.INPUTS), tuple(1.0 if i == 0 else 0.0 for i in range(7)))
    f = gf.fit_structure([t], X, y, solver="nnls")
    assert f.coefficients[0] >= 0  # the ln term cannot take the -0.5
    g = gf.fit_structure([t], X, y, solver="lstsq")
    assert g.coefficients[0] == pytest.approx(-0.5) and g.intercept == pytest.approx(1.0)


def test_shipped_formula_and_auto_ghost_velocity(tmp_path):
    """flume.ghost_velocity = "auto": the run uses the shipped formula's estimate."""
    from sphflume.flume import scene_from_case
    from sphflume.runner import describe, run_case

    case = case_mod.load("H50s2ks10(5)", ["flume.ghost_velocity='auto'", "run.end_time=0.1",
                                          "run.spinup=0.05", "run.threads=1",
                                          "output.frames=false"])
    assert case.flume.ghost_velocity == "auto"
    # u_g = auto with sps_form = auto: the eddy form and its formula
    assert case_mod.resolved_sps_form(case) == "eddy_laplacian"
    u_g, err = gf.estimate(0.05, 0.002, 0.01, 0.005, sps_form="eddy_laplacian")
    assert math.isfinite(u_g) and err > 0
    u_star = theory.friction_velocity(0.05, 0.002)
    assert abs(u_g) < 5 * u_star  # a ghost velocity of the order of u*, not the paper's 2 m/s
    scene = scene_from_case(case)
    assert scene.meta["ghost_velocity"] == pytest.approx(u_g)  # resolved when built
    assert any("auto" in line and f"{u_g:+.4f}" in line and f"+- {err:.4f}" in line
               for line in describe(case, scene))
    res = run_case(case, tmp_path / "run", quiet=True)
    import h5py

    with h5py.File(res.path) as f:
        assert f["results"].attrs["ghost_velocity"] == pytest.approx(u_g)
        assert "ghost_velocity = \"auto\"" in f.attrs["case_toml"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lines = gf.check_lines(0.05, 0.002, 0.01, 0.005, sps_form="eddy_laplacian")
    assert "fitted formula" in lines[0] and "corrupt" in lines[-1]


def test_check_prints_the_estimate(capsys):
    from sphflume.cli import main

    assert main(["check", "H50s2ks10(4)", "--set", "flume.ghost_velocity='auto'"]) == 0
    out = capsys.readouterr().out
    assert "ghost velocity u_g = auto" in out and "fitted formula" in out
    u_g, err = gf.estimate(0.05, 0.002, 0.01, 0.004, sps_form="eddy_laplacian")
    assert f"{u_g:+.4f} m/s +- {err:.4f}" in out and "eddy_laplacian SPS form" in out
    assert "the paper's eqs. 17-19 as printed" in out


def _write_rows(path, rows):
    import csv

    keys = sorted({k for r in rows for k in r})
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["name", *[k for k in keys if k != "name"]])
        w.writeheader()
        w.writerows(rows)


def test_fit_command_merges_tables_each_case_once(tmp_path, capsys):
    """`sphflume fit-ghost-velocity A.csv B.csv`: the rows of both tables, a case (H, s, ks,
    dp) in both counted once with the first table's row, whatever its name there."""
    from sphflume.cli import main

    rows = [r for r in _synthetic_rows(noise=0.0) if r["Re_star"] > 70]
    for i, r in enumerate(rows):
        r["name"] = f"case{i}"
    half = len(rows) // 2
    _write_rows(tmp_path / "a.csv", rows[: half + 3])
    wrong = [{**r, "name": f"other{i}", "u_g_over_u_star": 99.0}  # 3 cases also in a.csv
             for i, r in enumerate(rows[half:])]
    _write_rows(tmp_path / "b.csv", wrong)
    out = tmp_path / "f.json"
    assert main(["fit-ghost-velocity", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"),
                 "--out", str(out), "--generations", "5", "--population", "20"]) == 0
    data = gf.load_data(out)
    assert data["source"]["table"] == "a.csv + b.csv"
    assert data["source"]["rows"] == len(rows)  # not len(rows) + 3
    capsys.readouterr()


@pytest.mark.parametrize("form", sorted(gf.DATA_FILES))
def test_shipped_formula_is_the_fit_of_its_committed_tables(form):
    """Each shipped formula file names the committed results tables it was fitted on, whose
    rows ran its SPS form; on those tables' finished rows it reproduces u_g/u* with the RMS
    it records, and every case within 4 times that RMS (a file that drifted from its tables
    fails)."""
    from pathlib import Path

    from sphflume import sweep

    data = gf.load_data(sps_form=form)
    assert data["source"].get("sps_form", "stress") == form
    results = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
    tables = [results / t for t in data["source"]["table"].split(" + ")]
    assert all(t.is_file() for t in tables), tables
    rows = [r for r in sweep.read_tables(tables) if r["status"] == "done"
            and math.isfinite(r["u_g_over_u_star"])]
    assert len(rows) == data["source"]["rows"]
    assert gf.table_sps_form(rows) == form
    for reg, fit in data["regimes"].items():
        sel = [r for r in rows if theory.regime(r["Re_star"]) == reg]
        assert len(sel) == fit["n_cases"]
        f = gf.Formula.from_dict(fit["chosen"])
        X = np.array([[gf.inputs_of(r["H"], r["s"], r["ks"], r["dp"])[k] for k in gf.INPUTS]
                      for r in sel])
        res = f(X) - np.array([r["u_g_over_u_star"] for r in sel])
        # the table holds 6 significant digits of u_g/u*
        rms = math.sqrt(np.mean(res**2))
        assert rms == pytest.approx(fit["chosen"]["rmse"], rel=1e-4, abs=1e-5)
        assert np.all(np.abs(res) <= 4 * fit["chosen"]["rmse"] + 1e-5), (reg, res)


def test_auto_refuses_an_estimate_beyond_the_bound(monkeypatch):
    """An extrapolation gone astray (|u_g| > 5 U_log) is refused with a message saying what
    to do, as a number would be; a sane estimate is used as it is."""
    from sphflume import flume

    case = case_mod.load("H50s2ks10(4)")
    assert case.flume.ghost_velocity == "auto"  # the default
    U_log = theory.depth_mean_velocity(0.05, 0.002, 0.01)
    monkeypatch.setattr(gf, "estimate", lambda *a, **k: (6 * U_log, 0.01))
    with pytest.raises(ValueError, match=r"flume\.ghost_velocity = auto.*give flume\.ghost_velocity"):
        flume.resolved_ghost_velocity(case)
    monkeypatch.setattr(gf, "estimate", lambda *a, **k: (-0.02, 0.005))
    assert flume.resolved_ghost_velocity(case) == -0.02


def test_formula_per_sps_form(tmp_path):
    """The two SPS forms need different u_g for one flow, so each has its own formula: a
    case's estimate comes from the file of the form it runs (resolved), `check` names it,
    a table of mixed forms is refused, and a fit is written to its form's file."""
    from sphflume import flume

    stress = gf.explain(0.05, 0.002, 0.01, 0.004)
    eddy = gf.explain(0.05, 0.002, 0.01, 0.004, sps_form="eddy_laplacian")
    assert stress["sps_form"] == "stress" and eddy["sps_form"] == "eddy_laplacian"
    assert "wall_function" in eddy["beds"]
    # H50s2ks10(4): calibrated u_g of the stress form -0.020 to -0.024 m/s, the wall
    # function's end u_g with the eddy form +0.067 m/s (the formula's training row).
    assert stress["u_g"] == pytest.approx(-0.022, abs=0.006)
    assert eddy["u_g"] == pytest.approx(0.0668, abs=3 * eddy["expected_error"])
    assert eddy["outside"] == []  # a training case is inside its own ranges
    case = case_mod.load("H50s2ks10(4)", ["turbulence.sps_form='eddy_laplacian'"])
    assert flume.ghost_velocity_estimate(case)[0] == pytest.approx(eddy["u_g"])
    case = case_mod.load("H50s2ks10(4)", ["turbulence.sps_form='stress'"])
    assert flume.ghost_velocity_estimate(case)[0] == pytest.approx(stress["u_g"])
    lines = gf.check_lines(0.05, 0.002, 0.01, 0.004, sps_form="eddy_laplacian")
    assert "eddy_laplacian SPS form" in lines[0] and "wall-function runs" in lines[0]
    with pytest.raises(ValueError, match=r"turbulence\.sps_form = 'smagorinsky'"):
        gf.data_path("smagorinsky")

    rows = [r for r in _synthetic_rows(noise=0.0) if r["Re_star"] > 70][:8]
    mixed = [{**r, "sps_form": "stress" if i % 2 else "eddy_laplacian"} for i, r in enumerate(rows)]
    with pytest.raises(ValueError, match="different SPS forms"):
        gf.fit_table(mixed, generations=2, pop_size=10)
    data = gf.fit_table([{**r, "sps_form": "eddy_laplacian"} for r in rows], generations=2,
                        pop_size=10)
    assert data["source"]["sps_form"] == "eddy_laplacian"
    assert gf.fit_table(rows, generations=2, pop_size=10)["source"]["sps_form"] == "stress"


def test_auto_refuses_an_estimate_far_outside_its_training_targets(tmp_path):
    """A formula evaluated where it predicts far beyond the u_g/u* it was fitted on (held out
    of a fit with no other smooth condition at dp = 2 mm, the smooth fit gave -7.0 for a
    case whose wall function ends at +6.5) is refused on the ghost bed, with what to do; the
    wall function, whose nodes only start there, starts at the nearest end of the range."""
    import copy
    import json

    from sphflume import flume

    data = copy.deepcopy(gf.load_data(sps_form="eddy_laplacian"))
    e = gf.explain(0.05, 0.002, 5e-05, 0.004, sps_form="eddy_laplacian")
    assert e["regime"] == "smooth" and not e["beyond_targets"]
    ugs = e["u_g_over_u_star"]
    data["regimes"]["smooth"]["u_g_over_u_star_range"] = [ugs + 3.0, ugs + 3.5]
    path = tmp_path / "narrow.json"
    path.write_text(json.dumps(data))
    e2 = gf.explain(0.05, 0.002, 5e-05, 0.004, path=path)
    # margin: the range's width or a tenth of its magnitude, whichever is larger
    assert e2["beyond_targets"] and e2["u_g_over_u_star_allowed"][0] > ugs
    shipped = gf.check_lines(0.05, 0.002, 5e-05, 0.004, sps_form="eddy_laplacian")
    assert not any("far outside" in line for line in shipped)
    case = case_mod.load("H50s2ks005(4)")
    with pytest.raises(ValueError, match=r"far outside.*flume\.bed = .wall_function."):
        flume.resolved_ghost_velocity(case, path)
    wf = case_mod.load("H50s2ks005(4)", ["flume.bed=wall_function"])
    u_star = theory.friction_velocity(0.05, 0.002)
    assert flume.resolved_ghost_velocity(wf, path) == pytest.approx((ugs + 3.0) * u_star)
    assert flume.resolved_ghost_velocity(case) == pytest.approx(e["u_g"])  # the shipped file
