"""The case grid on Dask: grid files, the paper's grid, one task per case, resume, the
results table (CSV), progress and the figures of the paper's Figs. 12-13.

A grid file (TOML) lists values per key; the sweep runs the Cartesian product of every
list, less the combinations a filter refuses::

    [sweep]
    H = [0.05, 0.08, 0.1]                 # flow depth [m]
    s = [0.001, 0.002, 0.004]             # bed slope
    ks = [0.00005, 0.001, 0.002, 0.01]    # roughness [m]
    dp = [0.004]                          # particle spacing [m]
    mode = ["calibrate"]                  # calibrate | fixed | formula
    protocol = ["paper"]                  # a name of [protocol.NAME] (built in: paper)
    ghost_velocity = [-0.025]             # start of the secant, or the u_g of a fixed run
    filters = ["0.25 * ks < dp"]          # expressions that a case must satisfy (names: the
                                          # inputs, u_star, Re_star, regime, h_dp, ..., T, U,
                                          # mode, protocol, and swept case keys by key name)
    set = ["flume.length_H=4"]            # case overrides applied to every case
    formula = "fit.json"                  # formula file of mode formula / ghost_velocity
                                          # "auto" (default: the one shipped)
    "turbulence.model" = ["mixing_length"]  # any SECTION.KEY may be swept as a list

    [protocol.paper]                      # 8 s from the log law, averaged over 6-8 s
    end_time = 8.0
    spinup = 6.0
    lags = 0.0                            # spin-up at least lags x T, T = U/(2 g s)

A task is one case (:func:`run_task`): ``calibrate`` runs a search over fixed-u_g runs
(``sweep.method``: ``secant``, the default, or ``bounded-brent``, the over-runs methods of
``sphflume calibrate``), ``fixed`` one run at the given u_g, ``formula`` one run at u_g
from :func:`sphflume.ghost_formula.estimate`. Each case
has its folder ``OUT/cases/NAME/`` (its runs, and ``result.json`` once finished). The
sweep resumes: a case with a ``result.json`` is not run again, and inside a calibration a
run whose ``run.h5`` holds the complete result of the same case is read, not rerun (a run
in flight when the sweep was killed continues from its checkpoint). A case that fails is
recorded with its error message and the sweep goes on.

Everything the sweep needs from the run and calibration API goes through
:func:`_build_case` and :func:`_calibrate_case`. Nothing here knows the command line: bad
grids raise :class:`GridError` (a ``ValueError``), and ``sphflume sweep`` (cli.py) maps
errors and failed cases to exit codes.
"""

from __future__ import annotations

import ast
import copy
import csv
import itertools
import json
import math
import operator
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sphflume import case as case_mod
from sphflume import theory
from sphflume.case import AUTO, Case

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Keys of the [sweep] table with a short name, and the case key each one sets.
SHORT_KEYS = {
    "H": ("flow", "H"), "s": ("flow", "s"), "ks": ("flow", "ks"), "g": ("flow", "g"),
    "nu": ("flow", "nu"), "dp": ("numerics", "dp"), "ghost_velocity": ("flume", "ghost_velocity"),
}
MODES = ("calibrate", "fixed", "formula")
#: The searches over runs of a ``calibrate`` case (``brent`` is accepted for bounded-brent).
METHODS = ("secant", "bounded-brent")
#: Options of the [sweep] table that are not swept.
OPTIONS = {"filters", "set", "method", "max_runs", "x1", "threads", "name", "formula"}
#: The paper's protocol: start from the log law, 8 s, averaged over the last 2 s (§11).
BUILTIN_PROTOCOLS = {"paper": {"end_time": 8.0, "spinup": 6.0, "lags": 0.0}}
#: Columns of the results table, in order.
COLUMNS = [
    "name", "status", "error", "mode", "protocol", "end_time", "spinup", "cfl", "flume_mode",
    "H", "s", "ks", "dp", "g", "nu", "u_star", "Re_star", "regime",
    "h_dp", "ks_dp", "h_ks", "h_star", "dp_star", "ks_star", "Fr", "U_log", "lag_time",
    "u_g", "u_g_over_u_star", "u_g_start", "converged", "signed_outer_error",
    "mre_inner", "mre_main", "mre_surface", "depth_mean_u", "depth_mean_error",
    "gauges_mm", "max_gauge_error", "runs", "runs_reused", "runs_u_g", "particles", "steps",
    "wall_seconds", "task_seconds", "run_file",
    # the bed model; with the wall function, u_g is the bed's mean at the end and u_tau the
    # law of the wall's mean over the averaging window
    "bed", "u_tau_over_u_star",
    # the SPS momentum term's form the runs used (turbulence.sps_form resolved)
    "sps_form",
]


class GridError(ValueError):
    """An invalid grid file: the message names the key and what is allowed."""


# ----------------------------------------------------------------------------
# filters: arithmetic and comparisons over the case's inputs, nothing else
# ----------------------------------------------------------------------------

_BIN = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow, ast.Mod: operator.mod}
_CMP = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne}
_FUNCS: dict[str, Any] = {"sqrt": math.sqrt, "log": math.log, "exp": math.exp, "abs": abs, "min": min,
          "max": max}


def evaluate_filter(expr: str, env: dict[str, Any]) -> bool:
    """Evaluate a filter such as ``0.25 * ks < dp`` over ``env`` (numbers and words).

    Only numbers, strings, the names of ``env``, + - * / ** %, comparisons, and/or/not
    and the functions sqrt, log, exp, abs, min, max are allowed."""
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as err:
        raise GridError(f"filter {expr!r} is not an expression: {err.msg}") from None

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str)):
            return node.value
        if isinstance(node, ast.Name):
            if node.id not in env:
                raise GridError(f"filter {expr!r}: unknown name {node.id!r}; known: "
                                + ", ".join(sorted(env)))
            return env[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            return _BIN[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return not ev(node.operand)
        if isinstance(node, ast.BoolOp):
            vals = [ev(v) for v in node.values]
            return all(vals) if isinstance(node.op, ast.And) else any(vals)
        if isinstance(node, ast.Compare) and all(type(o) in _CMP for o in node.ops):
            left = ev(node.left)
            for op, comp in zip(node.ops, node.comparators):
                right = ev(comp)
                if not _CMP[type(op)](left, right):
                    return False
                left = right
            return True
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _FUNCS and not node.keywords):
            return _FUNCS[node.func.id](*[ev(a) for a in node.args])
        raise GridError(f"filter {expr!r}: {ast.dump(node)[:40]}... is not allowed (numbers, "
                        "input names, arithmetic, comparisons, and/or/not, "
                        + ", ".join(_FUNCS) + ")")

    return bool(ev(tree))


def dimensionless(H: float, s: float, ks: float, dp: float, g: float = theory.GRAVITY,
                  nu: float = theory.NU) -> dict[str, float]:
    """The candidate inputs of physics.md §8 and the case's hydraulic scales."""
    u_star = float(theory.friction_velocity(H, s, g))
    U = float(theory.depth_mean_velocity(H, s, ks, g=g, nu=nu))
    return {
        "u_star": u_star, "Re_star": u_star * ks / nu, "h_dp": H / dp, "ks_dp": ks / dp,
        "h_ks": H / ks, "h_star": H * u_star / nu, "dp_star": dp * u_star / nu,
        "ks_star": ks * u_star / nu, "U_log": U, "Fr": U / math.sqrt(g * H),
        "lag_time": U / (2 * g * s),
    }


# ----------------------------------------------------------------------------
# grid
# ----------------------------------------------------------------------------


@dataclass
class CaseSpec:
    """One case of a grid: everything a task needs, as plain data (picklable)."""

    name: str
    mode: str
    protocol: str
    end_time: float
    spinup: float
    overrides: list[str]
    inputs: dict[str, float]
    method: str = "secant"
    max_runs: int = 6
    x1: float | None = None
    formula: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class Grid:
    values: dict[str, list[Any]]
    protocols: dict[str, dict[str, float]]
    filters: list[str] = field(default_factory=list)
    overrides: list[str] = field(default_factory=list)
    method: str = "secant"
    max_runs: int = 6
    x1: float | None = None
    threads: int = 1
    name: str = ""
    source: str = ""
    formula: str | None = None

    def cases(self) -> list[CaseSpec]:
        """The cases of the grid, in file order of the lists, filters applied."""
        keys = list(self.values)
        out: list[CaseSpec] = []
        seen: set[str] = set()
        for combo in itertools.product(*(self.values[k] for k in keys)):
            point = dict(zip(keys, combo))
            spec = self._spec(point)
            if spec is None:
                continue
            if spec.name in seen:
                raise GridError(f"two cases of the grid have the name {spec.name!r}")
            seen.add(spec.name)
            try:
                _build_case(spec)
            except case_mod.CaseError as err:
                raise GridError(f"case {spec.name} of the grid is invalid: {err} (exclude it "
                                "with a filter)") from None
            out.append(spec)
        return out

    def _spec(self, point: dict[str, Any]) -> CaseSpec | None:
        base = copy.deepcopy(case_mod.DEFAULTS)
        for text in self.overrides:
            sec, key, val = case_mod.parse_override(text)
            case_mod.merge(base, {sec: {key: val}}, f"set {text!r} of the grid")
        flow, num = dict(base["flow"]), dict(base["numerics"])
        mode = point.get("mode", "calibrate")
        proto_name = point.get("protocol", "paper")
        inputs = {"H": flow["H"], "s": flow["s"], "ks": flow["ks"], "g": flow["g"],
                  "nu": flow["nu"], "dp": num["dp"]}
        overrides = list(self.overrides)
        extra_name = []
        swept: dict[str, Any] = {}
        for key, val in point.items():
            if key in ("mode", "protocol"):
                continue
            if key in SHORT_KEYS:
                sec, k = SHORT_KEYS[key]
                if key in inputs:
                    inputs[key] = float(val)
            else:
                sec, k = key.split(".", 1)
                extra_name.append(f"{k}={val}")
                swept[k] = val
            overrides.append(f"{sec}.{k}={_toml_value(val)}")
        dims = dimensionless(inputs["H"], inputs["s"], inputs["ks"], inputs["dp"], inputs["g"],
                             inputs["nu"])
        env = {**swept, **inputs, **dims, "mode": mode, "protocol": proto_name,
               "regime": str(theory.regime(dims["Re_star"])), "T": dims["lag_time"],
               "U": dims["U_log"]}
        if not all(evaluate_filter(f, env) for f in self.filters):
            return None
        proto = self.protocols[proto_name]
        spin = max(proto["spinup"], proto.get("lags", 0.0) * dims["lag_time"])
        end = spin + (proto["end_time"] - proto["spinup"])
        overrides += [f"run.end_time={end!r}", f"run.spinup={spin!r}",
                      f"run.threads={self.threads}"]
        name = case_mod.make_name(inputs["H"], inputs["s"], inputs["ks"], inputs["dp"])
        if mode == "fixed":
            ug = point.get("ghost_velocity", base["flume"]["ghost_velocity"])
            extra_name.insert(0, "ugauto" if ug == AUTO else f"ug{float(ug):+g}")
        name = "-".join([name, mode, proto_name] + extra_name)
        name = "".join(c if c.isalnum() or c in "-_.()+=" else "_" for c in name)
        overrides.append(f"case.name={json.dumps(name)}")
        return CaseSpec(name=name, mode=mode, protocol=proto_name, end_time=end, spinup=spin,
                        overrides=overrides, inputs=inputs, method=self.method,
                        max_runs=self.max_runs, x1=self.x1, formula=self.formula)


def _toml_value(val: Any) -> str:
    import tomli_w

    return tomli_w.dumps({"v": val}).split("=", 1)[1].strip()


def load_grid(path: str | Path) -> Grid:
    """Read and check a grid file (module docstring)."""
    p = Path(path)
    if not p.is_file():
        raise GridError(f"grid file {str(p)!r} does not exist")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as err:
        raise GridError(f"grid file {str(p)!r} is not valid TOML: {err}") from None
    return parse_grid(data, str(p))


def parse_grid(data: dict[str, Any], source: str = "<grid>") -> Grid:
    from sphflume import case as case_mod

    unknown = set(data) - {"sweep", "protocol"}
    if unknown:
        raise GridError(f"unknown table(s) {sorted(unknown)} in {source}; allowed: [sweep], "
                        "[protocol.NAME]")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise GridError(f"{source} needs a [sweep] table")
    protocols = copy.deepcopy(BUILTIN_PROTOCOLS)
    for pname, pv in (data.get("protocol") or {}).items():
        if not isinstance(pv, dict):
            raise GridError(f"[protocol.{pname}] in {source} must be a table")
        bad = set(pv) - {"end_time", "spinup", "lags"}
        if bad:
            raise GridError(f"[protocol.{pname}]: unknown key(s) {sorted(bad)}; allowed: "
                            "end_time, spinup, lags")
        pr = {"end_time": float(pv.get("end_time", 8.0)), "spinup": float(pv.get("spinup", 6.0)),
              "lags": float(pv.get("lags", 0.0))}
        if not 0 <= pr["spinup"] < pr["end_time"] or pr["lags"] < 0:
            raise GridError(f"[protocol.{pname}]: need 0 <= spinup < end_time and lags >= 0, "
                            f"got {pr}")
        protocols[pname] = pr
    values: dict[str, list[Any]] = {}
    opts: dict[str, Any] = {}
    for key, val in sw.items():
        if key in OPTIONS:
            opts[key] = val
            continue
        vals = val if isinstance(val, list) else [val]
        if not vals:
            raise GridError(f"sweep.{key} in {source} is an empty list")
        if key == "mode":
            for v in vals:
                if v not in MODES:
                    raise GridError(f"sweep.mode = {v!r} is not allowed; choose from {MODES}")
        elif key == "protocol":
            for v in vals:
                if v not in protocols:
                    raise GridError(f"sweep.protocol = {v!r}: no [protocol.{v}] table; known: "
                                    + ", ".join(protocols))
        elif key in SHORT_KEYS:
            if key == "ghost_velocity":
                ok = all(v == AUTO or (isinstance(v, (int, float)) and not isinstance(v, bool))
                         for v in vals)
            else:
                ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
                         for v in vals)
            if not ok:
                raise GridError(f"sweep.{key} = {val!r}: must be positive numbers"
                                + (" or 'auto'" if key == "ghost_velocity" else ""))
        elif "." in key:
            sec, k = key.split(".", 1)
            if sec not in case_mod.DEFAULTS or k not in case_mod.DEFAULTS[sec]:
                raise GridError(f"sweep.{key!r} in {source}: no case key {key}")
            if (sec, k) in (("run", "end_time"), ("run", "spinup")):
                raise GridError(f"sweep.{key!r}: the run times come from the protocol")
        else:
            raise GridError(f"unknown key sweep.{key} in {source}; allowed: "
                            + ", ".join(list(SHORT_KEYS) + ["mode", "protocol"]
                                        + sorted(OPTIONS)) + ", or a case key SECTION.KEY")
        values[key] = vals
    filters = opts.get("filters", [])
    overrides = opts.get("set", [])
    if not (isinstance(filters, list) and all(isinstance(f, str) for f in filters)):
        raise GridError("sweep.filters must be a list of expressions (strings)")
    if not (isinstance(overrides, list) and all(isinstance(f, str) for f in overrides)):
        raise GridError("sweep.set must be a list of SECTION.KEY=VALUE strings")
    method = {"brent": "bounded-brent"}.get(opts.get("method", "secant"),
                                            opts.get("method", "secant"))
    if method not in METHODS:
        raise GridError(f"sweep.method = {opts.get('method')!r}: choose 'secant' or "
                        "'bounded-brent' ('brent' for short)")
    max_runs = opts.get("max_runs", 6)
    if not isinstance(max_runs, int) or max_runs < 2:
        raise GridError(f"sweep.max_runs = {max_runs!r}: an integer >= 2")
    threads = opts.get("threads", 1)
    if not isinstance(threads, int) or threads < 0:
        raise GridError(f"sweep.threads = {threads!r}: an integer >= 0")
    x1 = opts.get("x1")
    if x1 is not None and not isinstance(x1, (int, float)):
        raise GridError(f"sweep.x1 = {x1!r}: a number [m/s]")
    formula = opts.get("formula")
    if formula is not None:
        if not isinstance(formula, str):
            raise GridError(f"sweep.formula = {formula!r}: the path of a formula file (JSON)")
        fp = Path(formula)
        if not fp.is_absolute() and source and Path(source).is_file():
            fp = Path(source).parent / fp
        if not fp.is_file():
            raise GridError(f"sweep.formula: no formula file {str(fp)!r}")
        formula = str(fp.resolve())
    grid = Grid(values, protocols, filters, overrides, method, max_runs,
                None if x1 is None else float(x1), threads, str(opts.get("name", "")), source,
                formula)
    return grid


def paper_grid_text(dp_mm: tuple[float, ...] = theory.GRID_DP_MM) -> str:
    """The paper's case grid (physics.md §11): 4 ks x 3 H x 3 s x the given dp, with the
    small-scale condition 0.25 ks < dp as a filter."""
    dps = ", ".join(f"{d / 1000:g}" for d in dp_mm)
    n_all = len(theory.GRID_KS) * len(theory.GRID_H) * len(theory.GRID_S) * len(dp_mm)
    n_kept = sum(1 for ks in theory.GRID_KS for _ in theory.GRID_H for _ in theory.GRID_S
                 for d in dp_mm if 0.25 * ks < d / 1000)
    return f"""# The case grid of Shi et al. (2019), section 4.1: 4 ks x 3 H x 3 s x {len(dp_mm)} dp =
# {n_all} cases, {n_kept} with the small-scale condition 0.25 ks < dp (36 hydraulic conditions).
# Written by `sphflume sweep --paper-grid`. Run with `sphflume sweep THIS_FILE`.
[sweep]
ks = [{", ".join(f"{k:g}" for k in theory.GRID_KS)}]  # m
H = [{", ".join(f"{h:g}" for h in theory.GRID_H)}]  # m
s = [{", ".join(f"{x:g}" for x in theory.GRID_S)}]
dp = [{dps}]  # m
mode = ["calibrate"]  # secant over runs of the protocol
protocol = ["paper"]
ghost_velocity = [-0.025]  # first secant point (the paper's value); the second is u_g - u*/2
filters = ["0.25 * ks < dp"]  # the paper's small-scale roughness condition
set = ["flume.mode='periodic'", "flume.length_H=4.0", "output.frames=false"]
method = "secant"
max_runs = 6

[protocol.paper]  # the paper's: log-law start, 8 s, averaged over 6-8 s
end_time = 8.0
spinup = 6.0

[protocol.steady]  # spin-up of at least 2 lag times T = U/(2 g s), then 2 s of averaging
end_time = 8.0
spinup = 6.0
lags = 2.0
"""


# ----------------------------------------------------------------------------
# the adapter to the run and calibration API
# ----------------------------------------------------------------------------


def _build_case(spec: CaseSpec) -> Case:
    """The resolved case of a spec (raises CaseError)."""
    return case_mod.load(None, spec.overrides)


def _calibrate_case(case: Case, folder: Path, spec: CaseSpec) -> dict[str, Any]:
    """Run one case of the sweep through the run and calibration API; return what was
    measured: the u_g used, the errors of its run, the runs made and reused.

    ``calibrate``: ``spec.method`` over fixed-u_g runs in ``folder/run-kk`` with run reuse;
    ``fixed``/``formula``: one run in ``folder/run`` (reused when complete). A u_g of
    "auto" (and every ``formula`` case) takes the fitted formula of ``spec.formula`` (the
    shipped one by default). The run folders are the case's own: one that holds another
    case's run (left by an earlier version of the grid) is replaced."""
    from sphflume import flume_calibration as fc
    from sphflume.flume import with_resolved_ghost_velocity

    if spec.mode == "formula":
        case = case.replace(flume={"ghost_velocity": AUTO})
    # "auto" becomes the formula's number, with the SPS form it resolved to pinned
    case = with_resolved_ghost_velocity(case, spec.formula)
    u_start = float(case.flume.ghost_velocity)
    if spec.mode == "calibrate":
        cal, res = fc.calibrate_runs(case, folder, method=spec.method, x1=spec.x1,
                                     maxiter=spec.max_runs, quiet=True, reuse=True,
                                     overwrite=True)
        fc.store(cal, res)
        runs = int(cal.info["runs"])
        reused = int(cal.info["runs_reused"])
        evals = [(e["x"], e["f"]) for e in cal.evaluations]
        wall = float(cal.info["runs_wall_seconds"])
        u_g, converged = float(cal.value), bool(cal.converged)
        message = cal.message
    else:
        res = fc.run_or_reuse(case, folder / "run", overwrite=True)
        runs, reused = 1, int(bool(res.extra.get("reused", False)))
        evals = [(u_start, fc.outer_error(res))]
        wall = res.wall_seconds
        u_g, converged, message = u_start, True, ""
    u_tau = math.nan
    if case.flume.bed == "wall_function" and res.path is not None:
        import h5py

        with h5py.File(res.path, "r") as f:
            r = f["results"].attrs
            u_g = float(r["ghost_velocity"])  # the bed's mean u_g at the end of the run
            u_tau = float(r.get("bed_friction_velocity", math.nan))
    return {
        "bed": case.flume.bed, "u_tau": u_tau, "sps_form": case_mod.resolved_sps_form(case),
        "u_g": u_g, "u_g_start": u_start, "converged": converged, "message": message,
        "signed_outer_error": fc.outer_error(res), "mre_inner": res.errors["inner"],
        "mre_main": res.errors["main"], "mre_surface": res.errors["surface"],
        "depth_mean_u": res.depth_mean_u, "gauges": [float(g) for g in res.gauges_mean],
        "runs": runs, "runs_reused": reused, "evaluations": evals,
        "particles": res.particles, "steps": res.steps, "wall_seconds": wall,
        "run_file": str(res.path) if res.path is not None else "",
    }


# ----------------------------------------------------------------------------
# one task
# ----------------------------------------------------------------------------


def case_folder(out: Path, name: str) -> Path:
    return Path(out) / "cases" / name


def base_row(spec: CaseSpec) -> dict[str, Any]:
    """Inputs and derived quantities of a case (no run needed)."""
    i = spec.inputs
    d = dimensionless(i["H"], i["s"], i["ks"], i["dp"], i["g"], i["nu"])
    flume_mode = next((o.split("=", 1)[1].strip("'\"") for o in reversed(spec.overrides)
                       if o.startswith("flume.mode=")), "periodic")
    try:  # the time step's CFL number is part of the protocol (the default moved 0.2 -> 0.4)
        cfl: float = _build_case(spec).numerics.cfl
    except ValueError:
        cfl = math.nan
    return {"name": spec.name, "status": "pending", "error": "", "mode": spec.mode,
            "protocol": spec.protocol, "end_time": spec.end_time, "spinup": spec.spinup,
            "cfl": cfl,
            "flume_mode": flume_mode, **i, **{k: d[k] for k in (
                "u_star", "Re_star", "h_dp", "ks_dp", "h_ks", "h_star", "dp_star", "ks_star",
                "Fr", "U_log", "lag_time")},
            "regime": str(theory.regime(d["Re_star"]))}


def run_task(spec_dict: dict[str, Any], out: str) -> dict[str, Any]:
    """One case of the sweep (a Dask task): returns its row of the results table.

    Holds an exclusive lock on the case folder while it works, so that a worker left over
    from a killed sweep and a new one never write the same runs. Never raises for a case
    that fails: the row says ``failed`` and carries the message."""
    import fcntl
    import traceback

    spec = CaseSpec(**spec_dict)
    folder = case_folder(Path(out), spec.name)
    folder.mkdir(parents=True, exist_ok=True)
    row = base_row(spec)
    t0 = time.perf_counter()
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        prior = read_result(folder)
        if prior is not None and prior["status"] != "failed":
            return prior
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        try:
            case = _build_case(spec)
            m = _calibrate_case(case, folder, spec)
            u_star = row["u_star"]
            H = spec.inputs["H"]
            gauges = m["gauges"]
            row.update({
                "status": "done" if m["converged"] else "not_converged",
                "error": m["message"] if not m["converged"] else "",
                "u_g": m["u_g"], "u_g_over_u_star": m["u_g"] / u_star,
                "u_g_start": m["u_g_start"], "converged": m["converged"],
                "signed_outer_error": m["signed_outer_error"],
                "mre_inner": m["mre_inner"], "mre_main": m["mre_main"],
                "mre_surface": m["mre_surface"], "depth_mean_u": m["depth_mean_u"],
                "depth_mean_error": m["depth_mean_u"] / row["U_log"] - 1,
                "gauges_mm": " ".join(f"{g * 1e3:.2f}" for g in gauges),
                "max_gauge_error": (max(abs(g / H - 1) for g in gauges) if gauges
                                    and all(math.isfinite(g) for g in gauges) else math.nan),
                "runs": m["runs"], "runs_reused": m["runs_reused"],
                "runs_u_g": " ".join(f"{x:+.5f}:{f * 100:+.2f}%" for x, f in m["evaluations"]),
                "particles": m["particles"], "steps": m["steps"],
                "wall_seconds": m["wall_seconds"], "run_file": m["run_file"],
                "bed": m["bed"], "u_tau_over_u_star": m["u_tau"] / u_star,
                "sps_form": m["sps_form"],
            })
        except Exception as err:  # a failed case is a row, not the end of the sweep
            row.update({"status": "failed", "error": f"{type(err).__name__}: {err}"})
            (folder / "traceback.txt").write_text(traceback.format_exc())
        row["task_seconds"] = time.perf_counter() - t0
        write_result(folder, row)
    return row


def read_result(folder: Path) -> dict[str, Any] | None:
    p = Path(folder) / "result.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def write_result(folder: Path, row: dict[str, Any]) -> None:
    p = Path(folder) / "result.json"
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(row, indent=1, default=float))
    os.replace(tmp, p)


# ----------------------------------------------------------------------------
# results table
# ----------------------------------------------------------------------------


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k, "")) for k in COLUMNS})
    os.replace(tmp, path)
    return path


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return v


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a results table, numbers as floats."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in r.items():
                try:
                    row[k] = float(v) if k not in ("name", "status", "error", "mode",
                                                   "protocol", "regime", "flume_mode",
                                                   "gauges_mm", "runs_u_g", "run_file",
                                                   "converged", "bed", "sps_form") else v
                except ValueError:
                    row[k] = math.nan if v == "" else v
            out.append(row)
    return out


def read_tables(paths: list[str] | list[Path]) -> list[dict[str, Any]]:
    """The rows of several results tables, each case once: a case (H, s, ks, dp: names
    differ between grids) in more than one table keeps the row of the first table that
    has it."""
    seen: set[tuple[float, ...]] = set()
    out = []
    for path in paths:
        for r in read_table(path):
            key = tuple(float(r[k]) for k in ("H", "s", "ks", "dp"))
            if key not in seen:
                seen.add(key)
                out.append(r)
    return out


# ----------------------------------------------------------------------------
# cost estimate
# ----------------------------------------------------------------------------

#: Seconds of one core per particle-step of the flume set (measured, sphflume.case).
SECONDS_PER_PARTICLE_STEP = case_mod.SECONDS_PER_PARTICLE_STEP
#: Runs per calibration of the secant in the reproduction (2-4, README).
RUNS_PER_CALIBRATION = 4


def estimate_cost(spec: CaseSpec) -> float:
    """Expected single-core seconds of a case: the particles and steps of
    :func:`sphflume.case.estimate` times the measured cost per particle-step, times the runs
    of a calibration."""
    est = case_mod.estimate(_build_case(spec))
    runs = RUNS_PER_CALIBRATION if spec.mode == "calibrate" else 1
    return runs * est.particles * est.steps * SECONDS_PER_PARTICLE_STEP


# ----------------------------------------------------------------------------
# the sweep
# ----------------------------------------------------------------------------


class _SweepProgress:
    """tqdm bar on a terminal (done, failed, running, ETA); plain lines in batch."""

    def __init__(self, total: int, done: int, failed: int, quiet: bool) -> None:
        self.total, self.done, self.failed = total, done, failed
        self.quiet = quiet
        self.t0 = time.perf_counter()
        self.finished_here = 0
        self.running = 0
        self.last_log = -math.inf
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done + failed, unit="case", desc="sweep",
                            bar_format="{desc} {n_fmt}/{total_fmt} |{bar}| {elapsed} {postfix}")

    def eta(self) -> float:
        left = self.total - self.done - self.failed
        if self.finished_here == 0:
            return math.nan
        return (time.perf_counter() - self.t0) / self.finished_here * left

    def text(self) -> str:
        eta = self.eta()
        eta_s = "?" if math.isnan(eta) else _duration(eta)
        return (f"{self.done} done, {self.failed} failed, {self.running} running, "
                f"{self.total - self.done - self.failed - self.running} waiting, ETA {eta_s}")

    def update(self, *, done: int = 0, failed: int = 0, running: int | None = None,
               line: str | None = None) -> None:
        self.done += done
        self.failed += failed
        self.finished_here += done + failed
        if running is not None:
            self.running = running
        if self.bar is not None:
            if line:
                self.bar.write(line)
            self.bar.n = self.done + self.failed
            self.bar.set_postfix_str(self.text())
        elif not self.quiet:
            now = time.perf_counter()
            if line:
                print(line, flush=True)
            if line or now - self.last_log >= 60:
                self.last_log = now
                print(f"sweep: {self.text()}", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _duration(sec: float) -> str:
    sec = int(round(sec))
    h, rem = divmod(sec, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


def _row_line(row: dict[str, Any]) -> str:
    if row["status"] == "failed":
        return f"{row['name']}: failed: {row['error']}"
    return (f"{row['name']}: {row['status']}, u_g = {row['u_g']:+.4f} m/s (u_g/u* = "
            f"{row['u_g_over_u_star']:+.3f}), MRE main {row['mre_main'] * 100:.2f} %, "
            f"near-surface {row['mre_surface'] * 100:.2f} %, {int(row['runs'])} run(s) "
            f"({int(row['runs_reused'])} reused), {row['task_seconds']:.0f} s")


def start_client(scheduler: str | None = None, workers: int | None = None,
                 memory_limit: str | float = "auto") -> Any:
    """A dask.distributed Client: on ``scheduler`` if given, else on a LocalCluster of
    ``workers`` single-threaded worker processes (default: one per core)."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    os.environ["OMP_NUM_THREADS"] = "1"  # inherited by the worker processes
    n = workers or os.cpu_count() or 1
    # The dashboard on a free port: with the default (":8787", also what None means here) a
    # second sweep or a test cluster on the same machine collides with the first one's.
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           memory_limit=memory_limit, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    return Client(cluster)


def _running(client: Any) -> int:
    try:
        proc = client.processing()
        threads = client.nthreads()
    except Exception:  # the scheduler is going away
        return 0
    return sum(min(len(keys), threads.get(w, 1)) for w, keys in proc.items())


def run_sweep(grid: Grid, out: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, retry_failed: bool = False, quiet: bool = False,
              memory_limit: str | float = "auto", figures: bool = True) -> list[dict[str, Any]]:
    """Run every case of ``grid`` as Dask tasks; returns the rows (also in OUT/results.csv).

    Cases with a ``result.json`` in their folder are taken from it (failed ones are run
    again with ``retry_failed``)."""
    from distributed import wait

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = grid.cases()
    if not specs:
        raise GridError("the grid has no case (check its lists and filters)")
    if grid.source and Path(grid.source).is_file():
        (out / "grid.toml").write_text(Path(grid.source).read_text())
    rows: dict[str, dict[str, Any]] = {}
    todo: list[CaseSpec] = []
    for spec in specs:
        prior = read_result(case_folder(out, spec.name))
        if prior is not None and not (retry_failed and prior["status"] == "failed"):
            rows[spec.name] = prior
        else:
            rows[spec.name] = base_row(spec)
            todo.append(spec)
    table = out / "results.csv"
    order = [s.name for s in specs]

    def save() -> None:
        write_table([rows[n] for n in order], table)

    save()
    n_failed = sum(1 for r in rows.values() if r["status"] == "failed")
    n_done = len(specs) - len(todo) - n_failed
    if not quiet:
        print(f"sweep: {len(specs)} cases, {n_done + n_failed} already finished, {len(todo)} to "
              f"run; table {table}", flush=True)
    if todo:
        client = start_client(scheduler, workers, memory_limit)
        progress = _SweepProgress(len(specs), n_done, n_failed, quiet)
        try:
            if not quiet:
                info = client.scheduler_info()
                nw = len(info.get("workers", {}))
                progress.update(line=f"sweep: dask scheduler {client.scheduler.address}, "
                                     f"{nw} worker(s)")
            futures = {client.submit(run_task, s.as_dict(), str(out), key=f"case-{s.name}",
                                     pure=False): s for s in todo}
            pending = set(futures)
            while pending:
                try:
                    finished, pending = wait(pending, timeout=2.0, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    finished = set()
                for fut in finished:
                    spec = futures[fut]
                    if fut.status == "finished":
                        row = fut.result()
                    else:  # the task could not report (a worker died, for example)
                        row = base_row(spec)
                        exc = fut.exception()
                        row.update({"status": "failed", "error": f"{type(exc).__name__}: {exc}"})
                        write_result(case_folder(out, spec.name), row)
                    rows[spec.name] = row
                    save()
                    progress.update(done=int(row["status"] != "failed"),
                                    failed=int(row["status"] == "failed"),
                                    running=_running(client), line=_row_line(row))
                progress.update(running=_running(client))
        finally:
            progress.close()
            cluster = getattr(client, "cluster", None)
            client.close()
            if cluster is not None and scheduler is None:
                cluster.close()
    result = [rows[n] for n in order]
    if figures and any(r["status"] in ("done", "not_converged") for r in result):
        for p in plot_table(result, out):
            if not quiet:
                print(f"wrote {p}", flush=True)
    return result


# ----------------------------------------------------------------------------
# figures
# ----------------------------------------------------------------------------

REGIME_COLOURS = {"smooth": "tab:blue", "transitional": "tab:orange", "rough": "tab:green"}
#: The candidate inputs of physics.md §8 with their axis labels.
DIMENSIONLESS_INPUTS = {"h_dp": "H/dp", "ks_dp": "ks/dp", "s": "s", "h_ks": "H/ks",
                        "h_star": "h* = H u*/ν", "dp_star": "d*p = dp u*/ν",
                        "ks_star": "k*s = ks u*/ν"}


def plot_table(rows: list[dict[str, Any]], out: str | Path) -> list[Path]:
    """MRE by zone per case (paper Fig. 13) and u_g/u* against each dimensionless input
    (Fig. 12), as PNG in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sphflume.plots import save_figure

    out = Path(out)
    ok = [r for r in rows if r["status"] in ("done", "not_converged")]
    ok.sort(key=lambda r: (["smooth", "transitional", "rough"].index(r["regime"]),
                           float(r["Re_star"]), float(r["dp"])))
    written: list[Path] = []
    x = np.arange(len(ok))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.32 * len(ok) + 2), 4.5))
    for k, (zone, lab) in enumerate((("mre_inner", "inner y < 0.2 H"),
                                     ("mre_main", "main 0.2-0.8 H"),
                                     ("mre_surface", "near-surface y > 0.8 H"))):
        ax.bar(x + (k - 1) * 0.27, [100 * float(r[zone]) for r in ok], 0.27, label=lab)
    ax.axhline(2.0, color="k", lw=0.8, ls="--", label="2 % (paper)")
    ax.set_xticks(x, [r["name"].split("-")[0] for r in ok], rotation=90, fontsize=7)
    ax.set_ylabel("MRE against the log law [%]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("MRE by zone per case (cf. paper Fig. 13)")
    save_figure(fig, out / "mre_by_zone.png", written, dpi=120)

    fig, axes = plt.subplots(2, 4, figsize=(14, 6.5))
    for ax, (key, lab) in zip(axes.flat, DIMENSIONLESS_INPUTS.items()):
        for reg, col in REGIME_COLOURS.items():
            sel = [r for r in ok if r["regime"] == reg]
            if sel:
                ax.plot([float(r[key]) for r in sel], [float(r["u_g_over_u_star"]) for r in sel],
                        "o", color=col, ms=4, label=reg)
        xs = [float(r[key]) for r in ok]
        if xs and min(xs) > 0 and max(xs) / min(xs) > 10:  # log only over a decade or more
            ax.set_xscale("log")
        else:
            ax.locator_params(axis="x", nbins=4)
        ax.set_xlabel(lab)
        ax.set_ylabel("u_g / u*")
        ax.axhline(0.0, color="k", lw=0.5)
    axes.flat[-1].axis("off")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle("calibrated u_g/u* against the dimensionless inputs (cf. paper Fig. 12)")
    save_figure(fig, out / "ug_vs_inputs.png", written, dpi=120)
    return written
