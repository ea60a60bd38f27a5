"""Case files: TOML with defaults, ``--set key=value`` overrides, and the paper's names.

A case has the sections below; every key has a default (``DEFAULTS``), and ``sphflume init``
writes them all with comments. Unknown sections or keys, wrong types and out-of-range values
are refused with one message naming the key, the value and what is allowed, before any
particle is built.

Paper-style names (physics.md §11): ``H{H mm}s{slope x 1000}ks{ks mm}({dp mm})``, e.g.
``H50s2ks10(2)`` is H = 0.05 m, s = 0.002, ks = 0.01 m, dp = 0.002 m. The slope digits are an
integer count of thousandths (``s2`` = ``s002`` = 0.002); a ks written with a leading zero is a
decimal fraction of a millimetre (``ks005`` = 0.05 mm), as in the paper's Fig. 11.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Any

DEFAULTS: dict[str, dict[str, Any]] = {
    "case": {
        "name": "",  # free text; when empty the paper-style name is used
    },
    "flow": {
        "H": 0.05,  # flow depth [m]
        "s": 0.002,  # bed slope tan(theta)
        "ks": 0.01,  # Nikuradse equivalent sand roughness [m]
        "g": 9.81,  # gravity [m/s^2]
        "nu": 1e-6,  # kinematic viscosity [m^2/s]
    },
    "flume": {
        "mode": "periodic",  # periodic | buffers
        "length_H": 4.0,  # flume length in units of H (paper: 50 with buffers)
        "wall_layers": 3,  # bed particle layers
        "ghost_velocity": -0.025,  # u_g of the bed in the shear terms [m/s]; `sphflume calibrate` finds it; auto = sphflume's fitted formula
        "buffer_velocity": "auto",  # U_buf [m/s]; auto = log-law depth mean; calibrated from the gauges
        "buffer_width_dp": 3.0,  # buffer width in dp (at least the kernel support 2h)
        "buffer_profile": "uniform",  # velocity in the buffers: uniform (paper) | log_law (log-law shape, depth mean U_buf)
        "initial": "log_law",  # log_law | uniform | rest
    },
    "numerics": {
        "dp": 0.004,  # particle spacing [m]
        "h_over_dp": 1.5,  # smoothing length / dp
        "c0": "auto",  # sound speed [m/s]; auto = 10 max(1.3 u_surface, sqrt(g H))
        "cfl": 0.2,
        "integrator": "symplectic",  # symplectic | predictor_corrector
        "kernel": "wendland_c2",  # wendland_c2 | cubic_spline
        "diffusion": "fourtakas",  # none | molteni | fourtakas
        "delta": 0.1,
        "viscosity": "laminar",  # laminar | artificial | none (a turbulence model needs laminar)
        "alpha": 0.01,  # artificial viscosity coefficient (viscosity = artificial)
        "pressure_form": "over_rho_product",  # over_rho_product | over_rho_squared
        "wall_pressure": "dbc",  # dbc | adami
        "no_slip": "prescribed",  # prescribed | adami
        "wall_average_time": 0.0,  # time-average the bed particles' density over this [s]; 0 = off
    },
    "turbulence": {
        "model": "mixing_length",  # none | smagorinsky | mixing_length | gotoh
        "cs": 0.12,  # Smagorinsky constant
        "ci": 0.0066,  # Yoshizawa isotropic constant
        "coles_pi": 0.0,  # wake strength in the mixing length
        "offset": True,  # heights from the reference bed 0.25 ks below the numerical bed
    },
    "run": {
        "end_time": 8.0,  # simulated time [s]
        "spinup": 6.0,  # averaging starts here [s]
        "sample_interval": 0.02,  # probe sampling interval [s]
        "output_interval": 0.5,  # particle frames in the HDF5 file [s]
        "x_window_H": "auto",  # [x0, x1] in H for the profile; auto = whole (periodic) or 35-45 H
        "gauges_H": "auto",  # gauge x positions in H; auto = 4 evenly spaced
        "threads": 0,  # OpenMP threads; 0 = all
        "checkpoint_interval": 1.0,  # checkpoint every this much simulated time [s]
        "checkpoint_wall_seconds": 300.0,  # and at least this often in wall time [s]
        "check_every": 50,  # run-time diagnostics every this many steps
        "density_band": 0.05,  # stop if any |rho/rho0 - 1| exceeds this
        "dt_collapse": 0.1,  # stop if dt falls below this fraction of its initial value
    },
    "output": {
        "folder": "",  # default runs/<case name>
        "frames": True,  # write particle frames
    },
}

_CHOICES = {
    ("flume", "mode"): ("periodic", "buffers"),
    ("flume", "buffer_profile"): ("uniform", "log_law"),
    ("flume", "initial"): ("log_law", "uniform", "rest"),
    ("numerics", "integrator"): ("symplectic", "predictor_corrector"),
    ("numerics", "kernel"): ("wendland_c2", "cubic_spline"),
    ("numerics", "diffusion"): ("none", "molteni", "fourtakas"),
    ("numerics", "pressure_form"): ("over_rho_product", "over_rho_squared"),
    ("numerics", "viscosity"): ("laminar", "artificial", "none"),
    ("numerics", "wall_pressure"): ("dbc", "adami"),
    ("numerics", "no_slip"): ("prescribed", "adami"),
    ("turbulence", "model"): ("none", "smagorinsky", "mixing_length", "gotoh"),
}
_LIST_AUTO = {("run", "x_window_H"), ("run", "gauges_H")}
_AUTO = {("flume", "buffer_velocity"), ("numerics", "c0"), ("flume", "ghost_velocity")} | _LIST_AUTO

NAME_RE = re.compile(r"^H(\d+(?:\.\d+)?)s(\d+)ks(\d+(?:\.\d+)?)(?:\((\d+(?:\.\d+)?)\))?$")


class CaseError(ValueError):
    """An invalid case: the message names the key, the value and what is allowed."""


def parse_name(name: str) -> dict[str, float]:
    """``H50s2ks10(2)`` -> {'H': 0.05, 's': 0.002, 'ks': 0.01, 'dp': 0.002} (dp optional)."""
    m = NAME_RE.match(name.strip())
    if not m:
        raise CaseError(
            f"case name {name!r} is not a paper-style name; expected H<mm>s<slope x 1000>ks<mm>"
            "(<dp mm>), e.g. H50s2ks10(2)"
        )
    h_mm, s_tok, ks_tok, dp_tok = m.groups()
    ks_mm = float("0." + ks_tok[1:]) if ks_tok.startswith("0") and len(ks_tok) > 1 else float(ks_tok)
    out = {"H": float(h_mm) / 1000, "s": int(s_tok) / 1000, "ks": ks_mm / 1000}
    if dp_tok is not None:
        out["dp"] = float(dp_tok) / 1000
    if out["H"] <= 0 or out["s"] <= 0 or out["ks"] <= 0:
        raise CaseError(f"case name {name!r}: H, s and ks must be positive")
    return out


def _mm(x_m: float) -> str:
    v = round(x_m * 1000, 6)
    if v >= 1 or v == 0:
        return f"{v:g}"
    # sub-millimetre: a leading zero then the decimals (0.05 mm -> "005")
    return "0" + f"{v:.6f}".split(".")[1].rstrip("0")


def make_name(H: float, s: float, ks: float, dp: float | None = None) -> str:
    """The canonical paper-style name; inverse of :func:`parse_name`."""
    slope = round(s * 1000, 9)
    if abs(slope - round(slope)) > 1e-9 or slope < 1:
        raise CaseError(f"s = {s}: a paper-style name needs a whole number of thousandths")
    name = f"H{_mm(H)}s{int(round(slope))}ks{_mm(ks)}"
    if dp is not None:
        name += f"({_mm(dp)})"
    return name


def _check_type(section: str, key: str, value: Any) -> Any:
    default = DEFAULTS[section][key]
    where = f"{section}.{key}"
    if (section, key) in _AUTO and value == "auto":
        return value
    if (section, key) in _LIST_AUTO:
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        ):
            raise CaseError(f"{where} = {value!r} is not allowed: must be a list of numbers or 'auto'")
        return [float(v) for v in value]
    if (section, key) in _AUTO or type(default) is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            auto = " or 'auto'" if (section, key) in _AUTO else ""
            raise CaseError(f"{where} = {value!r} is not allowed: must be a number{auto}")
        if not math.isfinite(value):
            raise CaseError(f"{where} = {value!r} is not allowed: must be finite")
        return float(value)
    if type(default) is bool:
        if not isinstance(value, bool):
            raise CaseError(f"{where} = {value!r} is not allowed: must be true or false")
        return value
    if type(default) is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(f"{where} = {value!r} is not allowed: must be an integer")
        return value
    if not isinstance(value, str):
        raise CaseError(f"{where} = {value!r} is not allowed: must be a string")
    choices = _CHOICES.get((section, key))
    if choices and value not in choices:
        raise CaseError(f"{where} = {value!r} is not allowed; choose one of "
                        + ", ".join(repr(c) for c in choices))
    return value


def merge(base: dict[str, dict[str, Any]], data: dict[str, Any], source: str) -> None:
    for section, values in data.items():
        if section not in DEFAULTS:
            raise CaseError(f"unknown section [{section}] in {source}; allowed: "
                            + ", ".join(DEFAULTS))
        if not isinstance(values, dict):
            raise CaseError(f"[{section}] in {source} must be a table of keys")
        for key, value in values.items():
            if key not in DEFAULTS[section]:
                raise CaseError(f"unknown key {section}.{key} in {source}; allowed in [{section}]: "
                                + ", ".join(DEFAULTS[section]))
            base[section][key] = _check_type(section, key, value)


def parse_override(text: str) -> tuple[str, str, Any]:
    """``flume.ghost_velocity=-0.03`` -> ('flume', 'ghost_velocity', -0.03). Values are TOML
    literals; a bare word is a string."""
    if "=" not in text:
        raise CaseError(f"--set {text!r}: expected SECTION.KEY=VALUE")
    path, raw = text.split("=", 1)
    parts = path.strip().split(".")
    if len(parts) != 2:
        raise CaseError(f"--set {text!r}: the key must be SECTION.KEY, e.g. run.end_time")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return parts[0], parts[1], value


def validate(case: dict[str, dict[str, Any]]) -> None:
    """Physical ranges, checked before any particle is built (raises CaseError)."""
    f, n, fl, r, t = case["flow"], case["numerics"], case["flume"], case["run"], case["turbulence"]
    H, dp = f["H"], n["dp"]

    def bad(key: str, value: Any, allowed: str) -> None:
        raise CaseError(f"{key} = {value!r} is not allowed: {allowed}")

    if not H > 0:
        bad("flow.H", H, "the depth must be positive [m]")
    if not 0 < f["s"] < 0.1:
        bad("flow.s", f["s"], "the slope must lie in (0, 0.1)")
    if f["ks"] < 0:
        bad("flow.ks", f["ks"], "the roughness must be >= 0 [m]")
    if f["ks"] == 0:
        bad("flow.ks", f["ks"], "a roughness > 0 is needed by the log law (use 5e-5 for smooth)")
    if not f["g"] > 0:
        bad("flow.g", f["g"], "must be positive")
    if not f["nu"] > 0:
        bad("flow.nu", f["nu"], "must be positive")
    if not dp > 0:
        bad("numerics.dp", dp, "the particle spacing must be positive [m]")
    if dp >= H / 4:
        bad("numerics.dp", dp, f"dp must be below H/4 = {H / 4:g} m (at least 4 particles over the depth)")
    if not 0.9 <= n["h_over_dp"] <= 3:
        bad("numerics.h_over_dp", n["h_over_dp"], "must lie in [0.9, 3]")
    if not 0 < n["cfl"] <= 1:
        bad("numerics.cfl", n["cfl"], "must lie in (0, 1]")
    if not 0 <= n["delta"] <= 1:
        bad("numerics.delta", n["delta"], "must lie in [0, 1]")
    if n["c0"] != "auto" and not n["c0"] > 0:
        bad("numerics.c0", n["c0"], "must be positive or 'auto'")
    if n["c0"] != "auto":
        from sphflume import theory

        u_max = float(theory.log_law(H, H, f["s"], f["ks"], g=f["g"], nu=f["nu"])) if f["ks"] > 0 else 0.0
        if n["c0"] < 10 * u_max:
            bad("numerics.c0", n["c0"], f"must be at least 10 times the expected maximum speed "
                f"u(H) = {u_max:.4g} m/s (log law), i.e. >= {10 * u_max:.4g} m/s, to keep the "
                "density within about 1 %")
    if n["wall_average_time"] < 0:
        bad("numerics.wall_average_time", n["wall_average_time"], "must be >= 0 [s] (0 = off)")
    if n["wall_average_time"] > 0 and n["wall_pressure"] != "dbc":
        bad("numerics.wall_average_time", n["wall_average_time"],
            "time averaging applies to DBC bed particles (numerics.wall_pressure = 'dbc')")
    if n["alpha"] < 0:
        bad("numerics.alpha", n["alpha"], "must be >= 0")
    if t["model"] != "none" and n["viscosity"] != "laminar":
        raise CaseError(
            f"unsupported effect combination: numerics.viscosity = {n['viscosity']!r} with "
            f"turbulence.model = {t['model']!r}; the SPS stress is added to the laminar term, so "
            "a turbulence model needs viscosity = 'laminar' (supported: laminar with any model; "
            "laminar, artificial or none with model = 'none')")
    if fl["wall_layers"] < 3:
        bad("flume.wall_layers", fl["wall_layers"], "at least 3 layers are needed to fill the kernel support 2h = 3 dp")
    if not fl["length_H"] > 0:
        bad("flume.length_H", fl["length_H"], "must be positive")
    support = 2 * n["h_over_dp"] * dp
    # 3 cells of at least one support across the period (the margin keeps floor(L / 2h) = 3
    # safe from rounding when L is exactly three supports).
    if fl["mode"] == "periodic" and fl["length_H"] * H < 3 * support * (1 + 1e-9):
        bad("flume.length_H", fl["length_H"], f"the periodic length must hold 3 kernel supports ({3 * support:g} m)")
    if fl["mode"] == "buffers" and fl["buffer_width_dp"] * dp < support - 1e-12:
        bad("flume.buffer_width_dp", fl["buffer_width_dp"], f"buffers must be at least the kernel support 2h = {2 * n['h_over_dp']:g} dp wide")
    if fl["buffer_velocity"] != "auto" and fl["buffer_velocity"] < 0:
        bad("flume.buffer_velocity", fl["buffer_velocity"], "must be >= 0 or 'auto'")
    if t["coles_pi"] < 0 or t["coles_pi"] > 1:
        bad("turbulence.coles_pi", t["coles_pi"], "must lie in [0, 1]")
    for key in ("cs", "ci"):
        if t[key] < 0:
            bad(f"turbulence.{key}", t[key], "must be >= 0")
    if not r["end_time"] > 0:
        bad("run.end_time", r["end_time"], "must be positive [s]")
    if not 0 <= r["spinup"] < r["end_time"]:
        bad("run.spinup", r["spinup"], f"must lie in [0, end_time = {r['end_time']})")
    for key in ("sample_interval", "output_interval"):
        if not r[key] > 0:
            bad(f"run.{key}", r[key], "must be positive [s]")
    for key in ("checkpoint_interval", "checkpoint_wall_seconds"):
        if not r[key] > 0:
            bad(f"run.{key}", r[key], "must be positive [s]")
    if r["check_every"] < 1:
        bad("run.check_every", r["check_every"], "must be an integer >= 1 [steps]")
    if not 0 < r["density_band"] < 1:
        bad("run.density_band", r["density_band"], "must lie in (0, 1)")
    if not 0 < r["dt_collapse"] < 1:
        bad("run.dt_collapse", r["dt_collapse"], "must lie in (0, 1)")
    if not (isinstance(r["threads"], int) and r["threads"] >= 0):
        bad("run.threads", r["threads"], "must be an integer >= 0 (0 = all)")
    xw = r["x_window_H"]
    if xw != "auto" and (len(xw) != 2 or not 0 <= xw[0] < xw[1] <= fl["length_H"]):
        bad("run.x_window_H", xw, f"must be [x0, x1] with 0 <= x0 < x1 <= length_H = {fl['length_H']}")
    gauges = r["gauges_H"]
    if gauges != "auto" and not all(0 <= g <= fl["length_H"] for g in gauges):
        bad("run.gauges_H", gauges, f"gauges must lie within [0, length_H = {fl['length_H']}]")


def warnings_for(case: dict[str, dict[str, Any]]) -> list[str]:
    """Physically doubtful but legal settings."""
    from sphflume import theory

    out = []
    f, n = case["flow"], case["numerics"]
    dy = theory.OFFSET_FRACTION * f["ks"]
    if dy >= n["dp"]:
        out.append(
            f"0.25 ks = {dy * 1e3:g} mm >= dp = {n['dp'] * 1e3:g} mm: the paper's small-scale "
            "roughness condition (0.25 ks < dp) is broken; the first fluid layer lies inside the "
            "roughness layer"
        )
    fr = theory.froude_number(f["H"], f["s"], f["ks"], g=f["g"], nu=f["nu"])
    if fr > 1:
        out.append(f"supercritical flow: Fr = {fr:.2f} > 1 (log-law estimate)")
    fl = case["flume"]
    # Measured on H50s2ks10, 50 H, u_g = -0.025 m/s: with the plug the runs at H/dp = 10 and
    # 12.5 finish, those at H/dp = 16.7 and 25 stop on the density check at t = 6.2 and 3.3 s.
    # The plug meets near-bed fluid almost at rest just past the inflow buffer and is thrown
    # upward there; the bed column under that corner compresses without bound.
    if fl["mode"] == "buffers" and fl["buffer_profile"] == "uniform" and f["H"] / n["dp"] > 15:
        out.append(
            f"buffers with the uniform plug at H/dp = {f['H'] / n['dp']:.1f} > 15: in "
            "H50s2ks10 the plug stopped on the density check next to the inflow buffer at "
            "H/dp = 16.7 and 25 (t = 6.2 and 3.3 s); flume.buffer_profile = \"log_law\" "
            "runs there")
    return out


# --- flume.ghost_velocity = "auto" -----------------------------------------------------------
# "auto" is resolved by sphflume's fitted formula (sphflume.ghost_formula, fitted by
# `sphflume fit-ghost-velocity` on a sweep's results table) just before a flume is built;
# the case keeps the word, the run file stores the value used (/results ghost_velocity).


def ghost_velocity_estimate(case: dict[str, dict[str, Any]]) -> tuple[float, float]:
    """(u_g, expected error) [m/s] of the fitted formula for the case's H, s, ks, dp, g, nu."""
    from sphflume import ghost_formula

    f = case["flow"]
    return ghost_formula.estimate(f["H"], f["s"], f["ks"], case["numerics"]["dp"], f["g"], f["nu"])


def resolved_ghost_velocity(case: dict[str, dict[str, Any]]) -> float:
    """flume.ghost_velocity as a number [m/s] ("auto": the fitted formula's estimate)."""
    u = case["flume"]["ghost_velocity"]
    return ghost_velocity_estimate(case)[0] if u == "auto" else float(u)


def with_resolved_ghost_velocity(case: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The case with flume.ghost_velocity a number (a copy if it was "auto")."""
    if case["flume"]["ghost_velocity"] != "auto":
        return case
    c = copy.deepcopy(case)
    c["flume"]["ghost_velocity"] = resolved_ghost_velocity(case)
    return c


def load(source: str | Path | None = None, overrides: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Resolve a case from a TOML file, a paper-style name, or the defaults (None)."""
    case = copy.deepcopy(DEFAULTS)
    if source is not None:
        src = str(source)
        path = Path(src)
        if src.endswith(".toml") or path.exists():
            if not path.is_file():
                raise CaseError(f"case file {src!r} does not exist")
            try:
                data = tomllib.loads(path.read_text())
            except tomllib.TOMLDecodeError as err:
                raise CaseError(f"case file {src!r} is not valid TOML: {err}") from None
            merge(case, data, src)
            if not case["case"]["name"]:
                case["case"]["name"] = path.stem
        else:
            parsed = parse_name(src)
            for key in ("H", "s", "ks"):
                case["flow"][key] = parsed[key]
            if "dp" in parsed:
                case["numerics"]["dp"] = parsed["dp"]
            case["case"]["name"] = src
    for text in overrides or []:
        section, key, value = parse_override(text)
        merge(case, {section: {key: value}}, f"--set {text}")
    validate(case)
    if not case["case"]["name"]:
        f = case["flow"]
        try:
            case["case"]["name"] = make_name(f["H"], f["s"], f["ks"], case["numerics"]["dp"])
        except CaseError:  # a slope that is not a whole number of thousandths
            case["case"]["name"] = (f"H{f['H'] * 1e3:g}mm_s{f['s']:g}_ks{f['ks'] * 1e3:g}mm_"
                                    f"dp{case['numerics']['dp'] * 1e3:g}mm")
    return case


def loads(text: str, source: str = "<case>") -> dict[str, dict[str, Any]]:
    """Resolve a case from TOML text (as stored in a run or checkpoint file)."""
    case = copy.deepcopy(DEFAULTS)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CaseError(f"{source} is not valid TOML: {err}") from None
    merge(case, data, source)
    validate(case)
    return case


def dumps(case: dict[str, dict[str, Any]]) -> str:
    """TOML text of a case (round-trips through :func:`load`)."""
    import tomli_w

    return tomli_w.dumps(case)


def template() -> str:
    """A commented case file with every key at its default."""
    lines = ["# sphflume case file. Every key is optional; shown values are the defaults.", ""]
    src = Path(__file__).read_text().splitlines()
    comments: dict[tuple[str, str], str] = {}
    section = None
    for line in src:
        m = re.match(r'^    "(\w+)": \{$', line)
        if m:
            section = m.group(1)
            continue
        m = re.match(r'^        "(\w+)": .*?#\s*(.*)$', line)
        if m and section:
            comments[(section, m.group(1))] = m.group(2)
        if line.startswith("}"):
            break
    import tomli_w

    for sec, values in DEFAULTS.items():
        lines.append(f"[{sec}]")
        for key, value in values.items():
            text = tomli_w.dumps({key: value}).strip()
            c = comments.get((sec, key))
            lines.append(f"{text}  # {c}" if c else text)
        lines.append("")
    return "\n".join(lines)
