"""sphflume's own formula for the bed's ghost velocity, by evolutionary polynomial
regression (EPR) with a multi-objective genetic algorithm, the paper's method (its
eqs. 17-19 as printed are corrupt: physics.md §8, :func:`sphflume.theory.epr_ghost_velocity`).

The model, for u*_g = u_g/u* in one regime (smooth Re* < 5, transitional, rough Re* > 70)::

    u*_g = a0 + sum_j a_j  prod_i X_i^e_ij  [ln(prod_i X_i^f_ij)]

with at most 4 terms, the exponents e, f from :data:`EXPONENTS`, the ln factor present when
some f is not zero, and the candidate inputs X of physics.md §8 (:data:`INPUTS`: H/dp, ks/dp,
s, H/ks, h* = H u*/nu, d*p = dp u*/nu, k*s = ks u*/nu). pymoo's NSGA-II searches the term
structures; for each structure the coefficients a are the least-squares (scipy ``lstsq``) or
non-negative least-squares (``nnls``, the paper's choice, with a free a0) solution. The
objectives are the fit error (RMS of u*_g) and the number of terms, so the search returns
a Pareto front: the best formula with 0, 1, ..., 4 terms.

The formula chosen from the front is the one with the fewest terms whose
leave-one-condition-out error (LOCO: every hydraulic condition H, s, ks in turn is left
out with all its dp, the coefficients refitted on the rest and the left-out cases
predicted) is within :data:`LOCO_MARGIN` of the smallest LOCO error on the front. That error
is the expected error that :func:`estimate` reports, unless the file also records a larger
held-out error (``held_out``: the whole search rerun without a condition and its estimate
compared with that condition's calibration, ``benchmarks/ghost_formula_evidence.py
--record``): LOCO keeps the structure chosen on every condition, so it flatters the formula
(on the dp = 4 mm grid, 0.02-0.18 u* against 0.18-0.99 u* held out).

The fitted formulas are shipped one file per form of the SPS momentum term
(turbulence.sps_form), since the two forms need different u_g for the same flow (the eddy
form transmits more stress across the first rows): ``sphflume/data/ghost_velocity_formula.json``
for the stress form, fitted on u_g calibrated over runs, and
``ghost_velocity_formula_eddy.json`` for the eddy-Laplacian form, fitted on the end u_g of
single wall-function runs (flume.bed = "wall_function" with that form: its nodes' u_g is the
bed the wall function finds, and a ghost bed with the eddy form at that u_g reproduces its
profile). ``sphflume fit-ghost-velocity TABLE.csv`` rewrites the file of the table's form.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sphflume import theory

#: Candidate inputs (physics.md §8), in genome order.
INPUTS = ("h_dp", "ks_dp", "s", "h_ks", "h_star", "dp_star", "ks_star")
#: Exponents a term may give an input (0 leaves it out).
EXPONENTS = (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0)
ZERO = EXPONENTS.index(0.0)
MAX_TERMS = 4
#: Choose the fewest terms whose LOCO error is within this fraction of the best one. LOCO
#: refits the coefficients but not the structure, and the search tries thousands of
#: structures, so a spurious extra term fits the noise and still lowers the LOCO error a
#: little: on synthetic data with 1 % noise (tests) a spurious third term lowered it by 6 %.
LOCO_MARGIN = 0.10
REGIMES = ("smooth", "transitional", "rough")
DATA_FILE = "ghost_velocity_formula.json"
#: The shipped formula file of each SPS form (turbulence.sps_form, resolved).
DATA_FILES = {"stress": DATA_FILE, "eddy_laplacian": "ghost_velocity_formula_eddy.json"}
#: log of each input over the four independent groups ln(H/dp), ln(ks/dp), ln s, ln d*p
#: (h* = H/dp d*p, k*s = ks/dp d*p, H/ks = (H/dp)/(ks/dp)): used to tell equivalent terms.
_BASIS = np.array([
    [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, -1, 0, 0], [1, 0, 0, 1], [0, 0, 0, 1],
    [0, 1, 0, 1]], dtype=float)


def inputs_of(H: float, s: float, ks: float, dp: float, g: float = theory.GRAVITY,
              nu: float = theory.NU) -> dict[str, float]:
    u_star = math.sqrt(g * H * s)
    return {"h_dp": H / dp, "ks_dp": ks / dp, "s": s, "h_ks": H / ks, "h_star": H * u_star / nu,
            "dp_star": dp * u_star / nu, "ks_star": ks * u_star / nu}


# ----------------------------------------------------------------------------
# terms and formulas
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Term:
    """prod X^outer [ln(prod X^inner)]; exponents per input of :data:`INPUTS`."""

    outer: tuple[float, ...]
    inner: tuple[float, ...] | None = None

    def values(self, X: np.ndarray) -> np.ndarray:
        """X: (n, len(INPUTS)) positive inputs."""
        logs = np.log(X)
        v = np.exp(logs @ np.asarray(self.outer))
        if self.inner is not None:
            v = v * (logs @ np.asarray(self.inner))
        return v

    def text(self) -> str:
        def mono(exps: tuple[float, ...]) -> str:
            parts = []
            for name, e in zip(INPUTS, exps):
                if e == 0:
                    continue
                parts.append(name if e == 1 else f"{name}^{e:g}")
            return " ".join(parts) if parts else "1"

        out = mono(self.outer)
        if self.inner is not None:
            ln = f"ln({mono(self.inner)})"
            out = ln if out == "1" else f"{out} {ln}"
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"outer": {n: e for n, e in zip(INPUTS, self.outer) if e},
                "inner": None if self.inner is None
                else {n: e for n, e in zip(INPUTS, self.inner) if e}}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Term:
        outer = tuple(float(d["outer"].get(n, 0.0)) for n in INPUTS)
        inner = (None if d.get("inner") is None
                 else tuple(float(d["inner"].get(n, 0.0)) for n in INPUTS))
        return Term(outer, inner)

    def canonical(self) -> tuple[tuple[float, ...], tuple[float, ...] | None, float]:
        """(outer exponents over the independent groups, unit direction of the ln argument
        over them, the factor taken out of the ln): equal for equivalent terms."""
        alpha = tuple(float(round(v, 9)) + 0.0 for v in _BASIS.T @ np.asarray(self.outer))
        if self.inner is None:
            return alpha, None, 1.0
        beta = _BASIS.T @ np.asarray(self.inner)
        k = int(np.argmax(np.abs(beta)))
        scale = float(beta[k])
        if abs(scale) < 1e-12:  # ln(1): the term is zero
            return alpha, tuple(0.0 for _ in beta), 0.0
        return alpha, tuple(float(round(v, 9)) + 0.0 for v in beta / scale), scale


def _genome_terms(x: np.ndarray) -> list[Term]:
    """Distinct non-constant terms of a genome (MAX_TERMS slots of 1 + 2 len(INPUTS))."""
    n = len(INPUTS)
    terms: list[Term] = []
    keys = set()
    for j in range(MAX_TERMS):
        g = x[j * (1 + 2 * n):(j + 1) * (1 + 2 * n)]
        if g[0] < 0.5:
            continue
        outer = tuple(EXPONENTS[int(v)] for v in g[1:1 + n])
        inner_e = tuple(EXPONENTS[int(v)] for v in g[1 + n:])
        inner = inner_e if any(inner_e) else None
        t = Term(outer, inner)
        alpha, beta, _ = t.canonical()
        if beta is None and not any(alpha):
            continue  # a constant: a0 already has it
        if beta is not None and not any(beta):
            continue
        key = (alpha, beta)
        if key in keys:
            continue
        keys.add(key)
        terms.append(t)
    return terms


def _library(n_in: int) -> list[tuple[tuple[int, int], ...]]:
    """Simple terms as (gene, value) settings of a slot: one power, one ln, or a power
    times a ln, of one input each."""
    nz = [v for v in range(len(EXPONENTS)) if v != ZERO]
    lib: list[tuple[tuple[int, int], ...]] = [((g, v),) for g in range(1, 1 + 2 * n_in)
                                              for v in nz]
    lib += [((1 + a, v), (1 + n_in + b, w)) for a in range(n_in) for b in range(n_in)
            for v in nz for w in nz]
    return lib


def _stepwise_seeds(X: np.ndarray, y: np.ndarray, max_terms: int, n_pairs: int = 300
                    ) -> list[np.ndarray]:
    """Genomes of the best formulas of 1..max_terms simple terms (:func:`_library`): the
    best single term, the best pair among the n_pairs best singles and every other term
    (exact least squares, by projection), then greedy additions with swaps. They seed the
    GA's first population: exact where the structure is simple, a start where it is not."""
    n_in = len(INPUTS)
    slot = 1 + 2 * n_in
    lib = _library(n_in)
    cols = []
    keep = []
    for i, mv in enumerate(lib):
        g = np.full(slot, ZERO)
        g[0] = 1
        for k, v in mv:
            g[k] = v
        terms = _genome_terms(np.concatenate([g, np.zeros((MAX_TERMS - 1) * slot, int)]))
        if not terms:
            continue
        term = terms[0]
        c = term.values(X)
        if np.all(np.isfinite(c)) and np.ptp(c) > 1e-12 * max(1.0, float(np.max(np.abs(c)))):
            cols.append(c)
            keep.append(i)
    if not cols or max_terms < 1:
        return []
    B = np.column_stack(cols)
    B = B - B.mean(axis=0)
    B = B / np.linalg.norm(B, axis=0)
    yc = y - y.mean()

    def sse_adding(chosen: list[int]) -> np.ndarray:
        """Residual sum of squares of y ~ 1 + B[chosen] + B[j], for every j."""
        if chosen:
            Q, _ = np.linalg.qr(B[:, chosen])
            r = yc - Q @ (Q.T @ yc)
            P = B - Q @ (Q.T @ B)
        else:
            r, P = yc, B
        norm2 = np.einsum("ij,ij->j", P, P)
        score = np.where(norm2 > 1e-10, (r @ P) ** 2 / np.maximum(norm2, 1e-300), 0.0)
        return float(r @ r) - score

    best_sets: dict[int, list[int]] = {}
    s1 = sse_adding([])
    best_sets[1] = [int(np.argmin(s1))]
    if max_terms >= 2:
        best: tuple[float, list[int]] = (math.inf, [])
        for a in np.argsort(s1)[:n_pairs]:
            s2 = sse_adding([int(a)])
            s2[a] = math.inf
            b = int(np.argmin(s2))
            if s2[b] < best[0]:
                best = (float(s2[b]), [int(a), b])
        best_sets[2] = best[1]
    for k in range(3, max_terms + 1):
        cur = list(best_sets[k - 1])
        s = sse_adding(cur)
        s[cur] = math.inf
        cur.append(int(np.argmin(s)))
        sse = float(np.min(s))
        floor = 1e-12 * float(yc @ yc)  # below it, a "better" swap is round-off
        improved, passes = True, 0
        while improved and passes < 20:  # swap each member for the best replacement
            improved, passes = False, passes + 1
            for i in range(len(cur)):
                rest = cur[:i] + cur[i + 1:]
                s = sse_adding(rest)
                s[rest] = math.inf
                j = int(np.argmin(s))
                if s[j] < sse * (1 - 1e-9) - floor:
                    cur, sse, improved = rest[:i] + [j] + rest[i:], float(s[j]), True
        best_sets[k] = cur
    genomes = []
    for _k, idx in sorted(best_sets.items()):
        x = np.full(MAX_TERMS * slot, ZERO)
        x[::slot] = 0
        for j, col in enumerate(idx):
            x[j * slot] = 1
            for gene, v in lib[keep[col]]:
                x[j * slot + gene] = v
        genomes.append(x)
    return genomes


def _design(terms: list[Term], X: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones(len(X))] + [t.values(X) for t in terms])


def solve(A: np.ndarray, y: np.ndarray, solver: str = "lstsq") -> np.ndarray | None:
    """Coefficients of y ~ A a (column 0 the intercept); None if A is rank deficient or not
    finite. The columns are scaled to unit RMS for the solve."""
    if not np.all(np.isfinite(A)):
        return None
    scale = np.sqrt(np.mean(A * A, axis=0))
    if np.any(scale == 0) or not np.all(np.isfinite(scale)):
        return None
    As = A / scale
    if solver == "lstsq":
        a, _res, rank, _sv = np.linalg.lstsq(As, y, rcond=1e-9)
        if rank < A.shape[1]:
            return None
    elif solver == "nnls":
        from scipy.optimize import nnls

        if np.linalg.matrix_rank(As, tol=1e-9 * np.sqrt(len(y))) < A.shape[1]:
            return None
        # a0 free in sign: split it into a positive and a negative part.
        B = np.column_stack([As[:, :1], -As[:, :1], As[:, 1:]])
        b = nnls(B, y, maxiter=50 * B.shape[1])[0]
        a = np.concatenate([[b[0] - b[1]], b[2:]])
    else:
        raise ValueError(f"solver must be 'lstsq' or 'nnls', got {solver!r}")
    return a / scale


@dataclass
class Formula:
    intercept: float
    coefficients: list[float]
    terms: list[Term]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        return self.intercept + sum((c * t.values(X) for c, t in zip(self.coefficients, self.terms)),
                                    np.zeros(len(X)))

    def text(self) -> str:
        out = f"{self.intercept:+.5g}"
        for c, t in zip(self.coefficients, self.terms):
            out += f" {'+' if c >= 0 else '-'} {abs(c):.5g} {t.text()}"
        return "u_g/u* = " + out.lstrip("+")

    def as_dict(self) -> dict[str, Any]:
        return {"intercept": self.intercept, "text": self.text(),
                "terms": [{"coefficient": c, **t.as_dict()}
                          for c, t in zip(self.coefficients, self.terms)]}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Formula:
        return Formula(float(d["intercept"]), [float(t["coefficient"]) for t in d["terms"]],
                       [Term.from_dict(t) for t in d["terms"]])


def fit_structure(terms: list[Term], X: np.ndarray, y: np.ndarray, solver: str = "lstsq"
                  ) -> Formula | None:
    a = solve(_design(terms, X), y, solver)
    if a is None:
        return None
    return Formula(float(a[0]), [float(v) for v in a[1:]], list(terms))


def loco_rmse(terms: list[Term], X: np.ndarray, y: np.ndarray, groups: np.ndarray,
              solver: str = "lstsq") -> float:
    """RMS error of u*_g on each hydraulic condition when it is left out of the fit."""
    errs = []
    for g in np.unique(groups):
        test = groups == g
        f = fit_structure(terms, X[~test], y[~test], solver)
        if f is None:
            return math.inf
        errs.append(f(X[test]) - y[test])
    if not errs:
        return math.nan
    return float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))


# ----------------------------------------------------------------------------
# the search
# ----------------------------------------------------------------------------


def search(X: np.ndarray, y: np.ndarray, *, solver: str = "lstsq", pop_size: int = 100,
           generations: int = 150, seed: int = 1, max_terms: int = MAX_TERMS
           ) -> dict[int, tuple[Formula, float]]:
    """NSGA-II over term structures; returns the Pareto front as {terms: (formula, rmse)},
    with the constant (0 terms) always included."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.config import Config
    from pymoo.core.problem import Problem
    from pymoo.core.sampling import Sampling
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.repair.rounding import RoundingRepair
    from pymoo.optimize import minimize

    Config.warnings["not_compiled"] = False
    n_in = len(INPUTS)
    slot = 1 + 2 * n_in
    n_var = MAX_TERMS * slot
    xu = np.full(n_var, len(EXPONENTS) - 1)
    xu[::slot] = 1
    # Slots past max_terms stay off.
    for j in range(max_terms, MAX_TERMS):
        xu[j * slot] = 0
    cache: dict[tuple[Any, ...], tuple[float, int, list[Term]]] = {}

    def evaluate(x: np.ndarray) -> tuple[float, int]:
        terms = _genome_terms(x)
        key = tuple(sorted((t.canonical()[:2] for t in terms), key=repr))
        if key not in cache:
            f = fit_structure(terms, X, y, solver)
            err = math.inf if f is None else float(np.sqrt(np.mean((f(X) - y) ** 2)))
            cache[key] = (err if math.isfinite(err) else 1e30, len(terms), terms)
        return cache[key][0], cache[key][1]

    class EPR(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=n_var, n_obj=2, xl=np.zeros(n_var), xu=xu, vtype=int)

        def _evaluate(self, x: np.ndarray, out: dict[str, Any], *args: Any, **kw: Any) -> None:
            out["F"] = np.array([evaluate(np.round(row).astype(int)) for row in x], dtype=float)

    seeds = _stepwise_seeds(X, y, max_terms)

    class Sparse(Sampling):
        """The stepwise formulas of :func:`_stepwise_seeds`, then random formulas with
        mostly zero exponents (few inputs per term)."""

        def _do(self, problem: Any, n_samples: int, **kw: Any) -> np.ndarray:
            rng = np.random.default_rng(seed)
            x = np.full((n_samples, n_var), ZERO)
            nz = rng.random((n_samples, n_var)) < 0.15
            x[nz] = rng.integers(0, len(EXPONENTS), nz.sum())
            x[:, ::slot] = rng.integers(0, 2, (n_samples, MAX_TERMS))
            for i, g in enumerate(seeds[:n_samples // 2]):
                x[i] = g
            return np.minimum(x, xu)

    algo = NSGA2(pop_size=pop_size, sampling=Sparse(),
                 crossover=SBX(prob=0.9, eta=3.0, vtype=float, repair=RoundingRepair()),
                 mutation=PM(prob=1.0, prob_var=2.0 / n_var, eta=3.0, vtype=float,
                             repair=RoundingRepair()),
                 eliminate_duplicates=True)
    minimize(EPR(), algo, ("n_gen", generations), seed=seed, verbose=False)
    # The front over everything evaluated (the cache), best per term count.
    best: dict[int, tuple[float, list[Term]]] = {}
    for err, k, terms in cache.values():
        if err < 1e30 and (k not in best or err < best[k][0]):
            best[k] = (err, terms)
    front: dict[int, tuple[Formula, float]] = {}
    const = fit_structure([], X, y, solver)
    assert const is not None
    front[0] = (const, float(np.sqrt(np.mean((const(X) - y) ** 2))))
    for k in sorted(best):
        if k == 0:
            continue
        f = fit_structure(best[k][1], X, y, solver)
        if f is not None and best[k][0] < min(e for _, e in front.values()):
            front[k] = (f, best[k][0])  # keep only members that improve on fewer terms
    return front


# ----------------------------------------------------------------------------
# fitting a table
# ----------------------------------------------------------------------------


def table_arrays(rows: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, u*_g, condition index) of the rows of a results table."""
    X = np.array([[float(r[k]) for k in INPUTS] for r in rows], dtype=float)
    y = np.array([float(r["u_g_over_u_star"]) for r in rows], dtype=float)
    cond = [(round(float(r["H"]), 9), round(float(r["s"]), 9), round(float(r["ks"]), 12))
            for r in rows]
    index = {c: i for i, c in enumerate(dict.fromkeys(cond))}
    return X, y, np.array([index[c] for c in cond])


def fit_rows(rows: list[dict[str, Any]], *, solver: str = "lstsq", generations: int = 150,
             pop_size: int = 100, seed: int = 1) -> dict[str, Any]:
    """Fit one regime (or any set of rows): the Pareto front with R^2 and LOCO error of each
    member, and the chosen formula."""
    X, y, groups = table_arrays(rows)
    n_cond = len(np.unique(groups))
    # A structure needs at least two conditions beyond its coefficients to be judged by
    # leaving one out.
    max_terms = max(0, min(MAX_TERMS, n_cond - 3))
    front = (search(X, y, solver=solver, generations=generations, pop_size=pop_size,
                    seed=seed, max_terms=max_terms) if max_terms > 0 and len(y) > 2 else
             {0: (fit_structure([], X, y, solver), float(np.std(y)))})
    sst = float(np.sum((y - y.mean()) ** 2))
    members = []
    for k, (f, rmse) in sorted(front.items()):
        assert f is not None
        res = f(X) - y
        members.append({
            "n_terms": k, **f.as_dict(), "rmse": rmse,
            "r2": 1 - float(np.sum(res ** 2)) / sst if sst > 0 else math.nan,
            "loco_rmse": loco_rmse(f.terms, X, y, groups, solver) if n_cond > 1 else math.nan,
        })
    finite = [m["loco_rmse"] for m in members if math.isfinite(m["loco_rmse"])]
    if finite:
        target = (1 + LOCO_MARGIN) * min(finite)
        chosen = next(m for m in members if m["loco_rmse"] <= target)
    else:
        chosen = members[0]
    ranges = {k: [float(X[:, i].min()), float(X[:, i].max())] for i, k in enumerate(INPUTS)}
    return {"n_cases": int(len(y)), "n_conditions": int(n_cond), "solver": solver,
            "chosen": chosen, "pareto": members, "ranges": ranges,
            "u_g_over_u_star_range": [float(y.min()), float(y.max())]}


def fit_table(rows: list[dict[str, Any]], *, solver: str = "lstsq", generations: int = 150,
              pop_size: int = 100, seed: int = 1, source: str = "") -> dict[str, Any]:
    """The formula data of a results table: one fit per regime with data, and one over all
    rows (used where a regime has none). Only rows of status ``done`` count."""
    ok = [r for r in rows if r.get("status") == "done"
          and math.isfinite(float(r.get("u_g_over_u_star", math.nan)))]
    if not ok:
        raise ValueError("the table has no finished calibration (status 'done')")
    form = table_sps_form(ok)
    data: dict[str, Any] = {
        "format": 1, "target": "u_g/u*", "inputs": list(INPUTS), "exponents": list(EXPONENTS),
        "source": {"table": source, "rows": len(ok),
                   "dp": sorted({float(r["dp"]) for r in ok}),
                   "protocols": sorted({str(r.get("protocol", "")) for r in ok}),
                   "modes": sorted({str(r.get("mode", "")) for r in ok}),
                   "sps_form": form,
                   "beds": sorted({str(r.get("bed") or "ghost_velocity") for r in ok})},
        "regimes": {},
    }
    for reg in REGIMES:
        sel = [r for r in ok if theory.regime(float(r["Re_star"])) == reg]
        if sel:
            data["regimes"][reg] = fit_rows(sel, solver=solver, generations=generations,
                                            pop_size=pop_size, seed=seed)
    data["all"] = fit_rows(ok, solver=solver, generations=generations, pop_size=pop_size,
                           seed=seed)
    return data


def table_sps_form(rows: list[dict[str, Any]]) -> str:
    """The SPS form (turbulence.sps_form, resolved) the rows were run with: a table written
    before the sweep had the column ran the stress form, the only one then. Rows of both
    forms are refused: their u_g answer different beds."""
    forms = {str(r.get("sps_form") or "stress") for r in rows}
    if len(forms) > 1:
        raise ValueError("the rows were run with different SPS forms (" + ", ".join(sorted(forms))
                         + "): their u_g differ for the same flow; fit one form's rows")
    form = forms.pop()
    if form not in DATA_FILES:
        raise ValueError(f"unknown SPS form {form!r} in the table (expected one of "
                         + ", ".join(DATA_FILES) + ")")
    return form


def report_lines(data: dict[str, Any]) -> list[str]:
    src = data["source"]
    lines = [f"fitted on {src['rows']} case(s) of {src['table'] or 'a table'}"
             f" (dp = {', '.join(f'{d * 1e3:g}' for d in src['dp'])} mm; SPS form "
             f"{src.get('sps_form', 'stress')})"]
    for reg, fit in list(data["regimes"].items()) + [("all regimes", data["all"])]:
        lines.append(f"{reg}: {fit['n_cases']} cases, {fit['n_conditions']} conditions; "
                     "Pareto front (terms, RMS, R^2, leave-one-condition-out RMS):")
        for m in fit["pareto"]:
            mark = "*" if m["n_terms"] == fit["chosen"]["n_terms"] else " "
            lines.append(f"  {mark} {m['n_terms']}: rms {m['rmse']:.4f}, R^2 {m['r2']:.3f}, "
                         f"LOCO {m['loco_rmse']:.4f}: {m['text']}")
    return lines


# ----------------------------------------------------------------------------
# the shipped formula
# ----------------------------------------------------------------------------


def data_path(sps_form: str = "stress") -> Path:
    """The shipped formula file of an SPS form (turbulence.sps_form, resolved)."""
    if sps_form not in DATA_FILES:
        raise ValueError(f"no ghost-velocity formula for turbulence.sps_form = {sps_form!r} "
                         "(expected one of " + ", ".join(DATA_FILES) + ")")
    return Path(str(resources.files("sphflume") / "data" / DATA_FILES[sps_form]))


_CACHE: dict[str, Any] = {}


def load_data(path: str | Path | None = None, sps_form: str = "stress") -> dict[str, Any]:
    p = Path(path) if path is not None else data_path(sps_form)
    key = str(p)
    if key not in _CACHE:
        if not p.is_file():
            raise ValueError(f"no fitted ghost-velocity formula at {p}; run `sphflume "
                             "fit-ghost-velocity TABLE.csv` on a sweep's results table")
        _CACHE[key] = json.loads(p.read_text())
    return _CACHE[key]


def write_data(data: dict[str, Any], path: str | Path | None = None) -> Path:
    """Write the formula data to ``path``, by default the shipped file of its SPS form."""
    p = Path(path) if path is not None else data_path(data["source"].get("sps_form", "stress"))
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=1, default=float) + "\n")
    _CACHE.pop(str(p), None)
    return p


def explain(H: float, s: float, ks: float, dp: float, g: float = theory.GRAVITY,
            nu: float = theory.NU, *, path: str | Path | None = None,
            sps_form: str = "stress") -> dict[str, Any]:
    """The fitted estimate with where it comes from: u_g [m/s], expected error [m/s]
    (the LOCO RMS of the chosen formula times u*), regime, the fit used, whether the case
    lies outside the fitted input ranges. ``sps_form`` picks the shipped file of that form
    (``path``, when given, is read instead)."""
    data = load_data(path, sps_form)
    re_star = float(theory.roughness_reynolds(H, s, ks, nu=nu, g=g))
    reg = str(theory.regime(re_star))
    fit = data["regimes"].get(reg)
    used = reg
    if fit is None or not math.isfinite(fit["chosen"]["loco_rmse"]):
        # no fit for this regime, or one over a single condition that nothing can check
        fit, used = data["all"], f"all regimes ({'too few' if fit else 'no'} {reg} cases)"
    f = Formula.from_dict(fit["chosen"])
    x = inputs_of(H, s, ks, dp, g, nu)
    X = np.array([[x[k] for k in INPUTS]])
    u_star = math.sqrt(g * H * s)
    ugs = float(f(X)[0])
    err = fit["chosen"]["loco_rmse"]
    if not math.isfinite(err):
        err = fit["chosen"]["rmse"] if fit["n_cases"] > 1 else math.nan
    # LOCO refits the coefficients of a structure chosen on every condition, so it flatters
    # the formula; the held-out evidence (benchmarks/ghost_formula_evidence.py: the whole
    # search rerun without the condition, then compared with its calibration) measures what
    # a new condition sees. Where the file records it, the larger of the two is reported.
    held = fit.get("held_out")
    err_from = "leave-one-condition-out RMS"
    if held and math.isfinite(held.get("rmse", math.nan)) and not held["rmse"] <= err:
        err, err_from = float(held["rmse"]), f"held-out RMS of {held['n']} conditions"
    # The ranges come from a results table written with 6 significant digits: a training
    # case's own inputs may lie up to 5e-6 outside them.
    outside = [k for k in INPUTS
               if not fit["ranges"][k][0] * (1 - 1e-5) <= x[k] <= fit["ranges"][k][1] * (1 + 1e-5)]
    # A regression evaluated where it predicts far beyond the targets it was fitted on is an
    # extrapolation gone astray: held out of a fit with no other smooth condition at dp =
    # 2 mm, the smooth fit gave u_g/u* = -7.0 for H50s2ks005(2), whose wall function ends at
    # +6.5 (main MRE 32 %), all its training cases lying at 6.5-9.4. More than the training
    # range's width beyond it is flagged (flume.resolved_ghost_velocity refuses it).
    lo, hi = fit["u_g_over_u_star_range"]
    margin = max(hi - lo, 0.1 * max(abs(lo), abs(hi)))
    target_range = (lo - margin, hi + margin)
    return {"u_g": ugs * u_star, "u_g_over_u_star": ugs, "expected_error": err * u_star,
            "u_g_over_u_star_trained": (lo, hi), "u_g_over_u_star_allowed": target_range,
            "beyond_targets": not target_range[0] <= ugs <= target_range[1],
            "expected_error_over_u_star": err, "expected_error_from": err_from,
            "regime": reg, "fit": used,
            "formula": f.text(), "n_cases": fit["n_cases"], "outside": outside,
            "sps_form": data["source"].get("sps_form", "stress"),
            "beds": data["source"].get("beds", ["ghost_velocity"])}


def estimate(H: float, s: float, ks: float, dp: float, g: float = theory.GRAVITY,
             nu: float = theory.NU, *, formula: str = "fitted",
             path: str | Path | None = None, sps_form: str = "stress") -> tuple[float, float]:
    """(u_g [m/s], expected error [m/s]) for a flume case.

    ``formula="fitted"``: sphflume's EPR formula (module docstring), its expected error the
    leave-one-condition-out RMS of the fit. ``formula="paper"``: the paper's eqs. 17-19 as
    printed (:func:`sphflume.theory.epr_ghost_velocity`, which warns that they are corrupt),
    expected error unknown (NaN). ``sps_form``: the SPS form the run uses, whose shipped
    formula is read (the paper's has one, for its stress form)."""
    if formula == "paper":
        return theory.epr_ghost_velocity(H, s, ks, dp, g=g, nu=nu), math.nan
    if formula != "fitted":
        raise ValueError(f"formula must be 'fitted' or 'paper', got {formula!r}")
    e = explain(H, s, ks, dp, g, nu, path=path, sps_form=sps_form)
    return e["u_g"], e["expected_error"]


def check_lines(H: float, s: float, ks: float, dp: float, g: float = theory.GRAVITY,
                nu: float = theory.NU, sps_form: str = "stress") -> list[str]:
    """What ``sphflume check`` prints about the formula estimates (``sps_form``: the form the
    case runs, whose formula is read)."""
    lines = []
    try:
        e = explain(H, s, ks, dp, g, nu, sps_form=sps_form)
        made = ("wall-function runs" if "wall_function" in e["beds"] else "calibrated cases")
        lines.append(f"  ghost velocity by sphflume's fitted formula for the {e['sps_form']} SPS "
                     f"form ({e['fit']}, {e['n_cases']} {made}): "
                     f"u_g = {e['u_g']:+.4f} m/s +- {e['expected_error']:.4f} "
                     f"({e['expected_error_from']}; u_g/u* = {e['u_g_over_u_star']:+.3f}); "
                     f"{e['formula']}")
        if e["outside"]:
            lines.append("  warning: the case lies outside the inputs the formula was fitted "
                         "on (" + ", ".join(e["outside"]) + "): an extrapolation")
        if e["beyond_targets"]:
            lo, hi = e["u_g_over_u_star_trained"]
            lines.append(f"  warning: u_g/u* = {e['u_g_over_u_star']:+.3f} lies far outside the "
                         f"{lo:.3f} to {hi:.3f} of the cases the formula was fitted on: "
                         "ghost_velocity = auto refuses it")
    except ValueError as err:
        lines.append(f"  ghost velocity formula: {err}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", theory.UnverifiedFormulaWarning)
        paper = theory.epr_ghost_velocity(H, s, ks, dp, g=g, nu=nu)
    lines.append(f"  the paper's eqs. 17-19 as printed give u_g = {paper:+.4g} m/s (corrupt: "
                 "they cannot reproduce the paper's own -0.025 m/s; not used)")
    return lines
