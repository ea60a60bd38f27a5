"""Case files: one typed schema, TOML with defaults, ``--set key=value`` overrides, and the
paper's names.

A case is a :class:`Case`: one frozen dataclass per section (:class:`Flow`, :class:`Flume`,
:class:`Numerics`, :class:`Turbulence`, :class:`Run`, :class:`Output`, and :class:`CaseInfo`
for ``[case]``). Each field carries its default, unit, comment and allowed words (the field
metadata, :func:`schema`); ``sphflume init`` writes the template generated from it. Unknown
sections or keys, wrong types and out-of-range values are refused with one message naming
the key, the value and what is allowed, before any particle is built.

One rule lives in one place: the case-level rules (depth against dp, the flume's length
against the kernel, run times, ...) are here; the engine's words and ranges (kernel names,
cfl, delta, ...) are the engine's, read from ``sphflume._core.Config`` (its ``choices()`` and
``validate()``), and reported under the case key that sets them.

Paper-style names (physics.md §11): ``H{H mm}s{slope x 1000}ks{ks mm}({dp mm})``, e.g.
``H50s2ks10(2)`` is H = 0.05 m, s = 0.002, ks = 0.01 m, dp = 0.002 m. The slope digits are an
integer count of thousandths (``s2`` = ``s002`` = 0.002); a ks written with a leading zero is a
decimal fraction of a millimetre (``ks005`` = 0.05 mm), as in the paper's Fig. 11.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from sphflume import _core, theory

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

AUTO = "auto"
#: |u_g| and U_buf at most this many times the log-law depth mean (a number, or auto's estimate).
VELOCITY_BOUND = 5.0
#: Rounding slack of sample times k * sample_interval against a window's ends.
_WINDOW_SLACK = 1e-9


@dataclass(frozen=True)
class Key:
    """What the schema knows of one key."""

    section: str
    name: str
    default: Any
    kind: type  # float, int, bool, str or list (a list of numbers)
    doc: str
    unit: str = ""
    choices: tuple[str, ...] | None = None  # allowed words (case-level keys)
    engine: str | None = None  # the engine key it sets (its words and ranges are the engine's)
    auto: bool = False  # "auto" is allowed

    @property
    def path(self) -> str:
        return f"{self.section}.{self.name}"

    def words(self) -> tuple[str, ...] | None:
        """The allowed words: the case's own, or the engine's for an engine enum key."""
        if self.choices is not None:
            return self.choices
        if self.engine is not None and self.kind is str:
            return tuple(_core.Config.choices()[self.engine])
        return None


def _key(default: Any, doc: str, *, unit: str = "", choices: tuple[str, ...] | None = None,
         engine: str | None = None, kind: type | None = None, auto: bool = False) -> Any:
    kind = kind or type(default)
    meta = {"doc": doc, "unit": unit, "choices": choices, "engine": engine, "kind": kind,
            "auto": auto or default == AUTO}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class CaseInfo:
    name: str = _key("", "free text; when empty the paper-style name is used")


@dataclass(frozen=True)
class Flow:
    H: float = _key(0.05, "flow depth", unit="m")
    s: float = _key(0.002, "bed slope tan(theta)")
    ks: float = _key(0.01, "Nikuradse equivalent sand roughness", unit="m")
    g: float = _key(9.81, "gravity", unit="m/s^2")
    nu: float = _key(1e-6, "kinematic viscosity", unit="m^2/s")
    rho0: float = _key(1000.0, "reference density of the water", unit="kg/m^3")


@dataclass(frozen=True)
class Flume:
    mode: str = _key("periodic", "flume layout", choices=("periodic", "buffers"))
    length_H: float = _key(4.0, "flume length in units of H (paper: 50 with buffers); built a "
                                "whole number of dp columns long")
    wall_layers: int = _key(3, "bed particle layers")
    ghost_velocity: float | str = _key(
        AUTO, "u_g of the bed in the shear terms, a number or auto; `sphflume calibrate` "
              "finds it; auto (default) = sphflume's formula fitted on the calibrated case "
              "grid (sphflume.ghost_formula), resolved when the flume is built; `sphflume "
              "check` prints its estimate and expected error",
        unit="m/s", kind=float, auto=True)
    bed: str = _key("ghost_velocity", "how the bed transmits its shear: ghost_velocity (paper: "
                                      "u_g in the pair terms) or wall_function (the law of the "
                                      "wall from the local flow, no calibration)", engine="bed")
    wall_function_form: str = _key("ghost_velocity", "wall function: how the bed transmits its "
                                                     "stress: ghost_velocity (the bed particles' "
                                                     "u_g set per node) or force (a force on the "
                                                     "near-bed fluid, the bed's shear terms off)",
                                   engine="wall_function_form")
    wall_function_response: float = _key(0.2, "wall function, ghost form: response time of "
                                              "the nodes' u_g", unit="s",
                                         engine="wall_function_response")
    wall_function_height: float = _key(0.5, "wall function: centre y_r of the reference band "
                                            "above the numerical bed, in H")
    wall_function_band: float = _key(0.3, "wall function: half-width b of the reference band, in "
                                          "H (default: the main zone 0.2-0.8 H)")
    wall_function_spacing: float = _key(1.0, "wall function: streamwise spacing of its nodes, "
                                             "in H")
    wall_function_filter: float = _key(0.1, "wall function: time constant of the reference "
                                            "velocity's filter; 0 = none", unit="s")
    wall_function_offset: bool = _key(False, "wall function: the law of the wall with the paper's "
                                             "offset 0.25 ks (default: none, the law the "
                                             "profiles are compared with)")
    buffer_velocity: float | str = _key(AUTO, "U_buf; auto = log-law depth mean; calibrated "
                                              "from the gauges", unit="m/s", kind=float)
    buffer_width_dp: float = _key(3.0, "buffer width in dp (at least the kernel support 2h)")
    buffer_profile: str = _key("uniform", "velocity in the buffers: uniform (paper), log_law "
                                          "(log-law shape, depth mean U_buf) or measured "
                                          "(flume.buffer_shape, depth mean U_buf)",
                               choices=("uniform", "log_law", "measured"))
    buffer_shape: list[float] = _key(
        [], "buffer_profile = measured: the buffers' velocity at equally spaced heights from "
            "the bed to H, any scale (normalised to depth mean 1), e.g. the averaged profile "
            "of a periodic run of the same case, which `sphflume buffer-shape RUN.h5` prints "
            "(sphflume.flume.measured_shape)", kind=list)
    buffer_bed_ramp_H: float = _key(
        0.0, "buffers: the bed's ghost velocity under the inflow buffer is the buffer's "
             "near-bed velocity, and ramps (cosine) to u_g over this length past it, in H; "
             "0 = off (the paper's bed, u_g everywhere)", unit="H")
    buffer_bed_hold_H: float = _key(
        0.0, "buffers: the bed keeps the buffers' hydrostatic state this far past the inflow "
             "buffer, in H (0: under the buffers and beyond the ends only)", unit="H",
        engine="buffer_bed_hold")
    initial: str = _key("log_law", "initial velocity", choices=("log_law", "uniform", "rest"))
    buffer_control: str = _key(
        "velocity", "buffers: velocity = the buffers force U_buf (paper); discharge = they "
                    "carry the unit discharge U_buf H, their velocity set every sample to "
                    "U_buf H / their depth (sphflume.level: the outflow buffer piles the "
                    "arriving flow's upper rows up, so U_buf alone passes more than U_buf H)",
        choices=("velocity", "discharge"))
    # 0.5 s: the strip over the two buffers (6 dp) moves by up to a particle's volume, dp / 6
    # of depth, as particles cross its edges; 25 samples (at 0.02 s) average that down about
    # fivefold, while 0.5 s stays short against the 50 H flume's own times (the fill time
    # L / U and the period of the long wave between the buffers, 8 and 7 s). A depth moving
    # at dh/dt makes the filtered one lag by about filter * dh/dt, and the discharge err by
    # that over h (tests/test_level.py runs a short flume, whose transients are fast, at 0.05).
    buffer_discharge_filter: float = _key(
        0.5, "buffer_control = discharge: time constant of the low-pass filter on the buffers' "
             "depth (against the particle-count noise of the strip, 6 dp wide)", unit="s")
    level_window: list[float] = _key(
        [], "buffers: [t0, t1]: the gauges' mean depth averaged over t0-t1 s and the water "
            "topped up at t1 so that it reads H (sphflume.level: a recycled flume's water is "
            "fixed by its fill, and the developing stretch past the inflow holds more than the "
            "normal depth); t1 before run.spinup; [] = off (the fill only)",
        unit="s", kind=list)


@dataclass(frozen=True)
class Numerics:
    dp: float = _key(0.004, "particle spacing", unit="m")
    h_over_dp: float = _key(1.5, "smoothing length / dp", engine="h")
    c0: float | str = _key(AUTO, "sound speed; auto = 10 max(1.3 u_surface, sqrt(g H))",
                           unit="m/s", kind=float, engine="c0")
    # 0.4, twice the engine's 0.2 (physics.md §9): over the 24 calibrated grid conditions at
    # dp = 4 mm every run at 0.4 stayed stable and its MRE by zone matched the run at 0.2
    # within the noise (benchmarks/results/cfl_grid.md), as did the validation case at dp =
    # 2 mm, periodic and in the paper's 50 H flume (cfl_study.md); the run costs half.
    cfl: float = _key(0.4, "Courant number of the time step (0.2 halves it; see the README)",
                      engine="cfl")
    integrator: str = _key("symplectic", "time integration", engine="integrator")
    kernel: str = _key("wendland_c2", "smoothing kernel", engine="kernel")
    diffusion: str = _key("fourtakas", "density diffusion", engine="diffusion")
    delta: float = _key(0.1, "density diffusion coefficient", engine="delta")
    viscosity: str = _key("laminar", "viscous term (a turbulence model needs laminar)",
                          engine="viscosity")
    alpha: float = _key(0.01, "artificial viscosity coefficient (viscosity = artificial)",
                        engine="alpha")
    pressure_form: str = _key("over_rho_product", "pressure gradient form",
                              engine="pressure_form")
    wall_pressure: str = _key("dbc", "bed pressure treatment", engine="wall_pressure")
    no_slip: str = _key("prescribed", "bed velocity in the shear terms", engine="no_slip")
    pair_loop: str = _key(
        "symmetric", "force loop: symmetric = each fluid pair evaluated once and its terms "
        "added to both particles (faster: README, Step cost); gather = every particle sums "
        "over all its neighbours, each pair evaluated twice; the two agree to round-off",
        choices=("symmetric", "gather"))
    wall_average_time: float = _key(0.0, "time-average the bed particles' density over this; "
                                         "0 = off", unit="s", engine="wall_average_time")


@dataclass(frozen=True)
class Turbulence:
    model: str = _key("mixing_length", "eddy viscosity of the SPS stress", engine="turbulence")
    cs: float = _key(0.12, "Smagorinsky constant", engine="cs")
    ci: float = _key(0.0066, "Yoshizawa isotropic constant", engine="ci")
    coles_pi: float = _key(0.0, "wake strength in the mixing length", engine="coles_pi")
    offset: bool = _key(True, "heights from the reference bed 0.25 ks below the numerical bed")
    stress_update: str = _key(
        "lagged", "SPS stress in the force pass: lagged = from the previous evaluation's "
        "strain rate, summed by the force pass itself (one pair pass per evaluation, as "
        "DualSPHysics), current = from this evaluation's (a strain-rate pass before each)",
        choices=("current", "lagged"))
    sps_form: str = _key(
        AUTO, "form of the SPS momentum term: stress = the divergence of tau (Dalrymple & "
        "Rogers 2006, DualSPHysics, the paper; the calibrated u_g and the fitted formula were "
        "made with it), eddy_laplacian = the eddy viscosity in the laminar term's compact "
        "operator, which damps the row-to-row zigzag the stress form cannot see (README, "
        "Wall function); auto (default) = eddy_laplacian with flume.bed = wall_function "
        "and with flume.ghost_velocity = auto (whose formula is the eddy form's), stress with "
        "the ghost-velocity bed at a given u_g (calibrated u_g were made with it)", choices=("stress", "eddy_laplacian"),
        engine="sps_form")


@dataclass(frozen=True)
class Run:
    end_time: float = _key(8.0, "simulated time", unit="s")
    spinup: float = _key(6.0, "averaging starts here", unit="s")
    sample_interval: float = _key(0.02, "probe sampling interval", unit="s")
    output_interval: float = _key(0.5, "particle frames in the HDF5 file", unit="s")
    x_window_H: list[float] | str = _key(AUTO, "[x0, x1] in H for the profile; auto = whole "
                                               "(periodic) or 35-45 H", kind=list)
    stations_H: list[float] | str = _key(
        AUTO, "centres in H of extra velocity profiles along the flume (how the flow develops), "
        "averaged like the main one over windows run.station_width_H wide; auto = 10, 20, 30, "
        "40 H in a buffered flume 50 H or longer, none otherwise; [] = none", kind=list)
    station_width_H: float = _key(5.0, "width of each station's window", unit="H")
    gauges_H: list[float] | str = _key(AUTO, "gauge x positions in H; auto = 4 evenly spaced",
                                       kind=list)
    threads: int = _key(0, "OpenMP threads; 0 = all cores")
    adaptive_threads: bool = _key(True, "run on fewer threads while that is measured to be "
                                        "faster (another job holding a core); the results "
                                        "are the same either way")
    checkpoint_interval: float = _key(1.0, "checkpoint every this much simulated time",
                                      unit="s")
    checkpoint_wall_seconds: float = _key(300.0, "and at least this often in wall time",
                                          unit="s")
    check_every: int = _key(50, "run-time diagnostics every this many steps")
    warn_wall_hours: float = _key(24.0, "warn when the estimated wall time of the run exceeds "
                                        "this", unit="h")
    warn_particles: int = _key(1_000_000, "warn when the flume holds more particles than this")
    density_band: float = _key(0.05, "stop if any |rho/rho0 - 1| exceeds this")
    dt_collapse: float = _key(0.1, "stop if dt falls below this fraction of its initial value")


@dataclass(frozen=True)
class Output:
    folder: str = _key("", "output folder; default runs/<case name>")
    frames: bool = _key(True, "write particle frames")


_SECTIONS: dict[str, type] = {
    "case": CaseInfo, "flow": Flow, "flume": Flume, "numerics": Numerics,
    "turbulence": Turbulence, "run": Run, "output": Output,
}


@dataclass(frozen=True)
class Case:
    """A resolved, validated case (build one with :func:`load`, :func:`loads` or
    :meth:`replace`)."""

    case: CaseInfo = field(default_factory=CaseInfo)
    flow: Flow = field(default_factory=Flow)
    flume: Flume = field(default_factory=Flume)
    numerics: Numerics = field(default_factory=Numerics)
    turbulence: Turbulence = field(default_factory=Turbulence)
    run: Run = field(default_factory=Run)
    output: Output = field(default_factory=Output)

    @property
    def name(self) -> str:
        return self.case.name

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {sec: {k.name: _copy(getattr(getattr(self, sec), k.name)) for k in keys}
                for sec, keys in schema().items()}

    def replace(self, **sections: dict[str, Any]) -> Case:
        """A validated copy with some keys changed: ``case.replace(flume={"ghost_velocity":
        -0.03})``; values are checked as in a case file."""
        data = self.to_dict()
        merge(data, sections, "replace()")
        return _from_dict(data)


def _copy(v: Any) -> Any:
    return list(v) if isinstance(v, list) else v


def schema() -> dict[str, list[Key]]:
    """Every section's keys with their default, type, unit, comment and allowed words."""
    out: dict[str, list[Key]] = {}
    for sec, cls in _SECTIONS.items():
        keys = []
        for f in dataclasses.fields(cls):
            m = f.metadata
            default = (cast(Any, f.default_factory)() if f.default is dataclasses.MISSING
                       else f.default)
            keys.append(Key(sec, f.name, default, m["kind"], m["doc"], m["unit"], m["choices"],
                            m["engine"], m["auto"]))
        out[sec] = keys
    return out


def _keys() -> dict[tuple[str, str], Key]:
    return {(k.section, k.name): k for keys in schema().values() for k in keys}


#: The defaults as a nested dict (section -> key -> value).
DEFAULTS: dict[str, dict[str, Any]] = Case().to_dict()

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


def _check_type(key: Key, value: Any) -> Any:
    where = key.path
    if key.auto and value == AUTO:
        return value
    auto = " or 'auto'" if key.auto else ""
    if key.kind is list:
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        ):
            raise CaseError(f"{where} = {value!r} is not allowed: must be a list of numbers{auto}")
        return [float(v) for v in value]
    if key.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseError(f"{where} = {value!r} is not allowed: must be a number{auto}")
        if not math.isfinite(value):
            raise CaseError(f"{where} = {value!r} is not allowed: must be finite")
        return float(value)
    if key.kind is bool:
        if not isinstance(value, bool):
            raise CaseError(f"{where} = {value!r} is not allowed: must be true or false")
        return value
    if key.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(f"{where} = {value!r} is not allowed: must be an integer")
        return value
    if not isinstance(value, str):
        raise CaseError(f"{where} = {value!r} is not allowed: must be a string")
    words = key.words()
    if words and value not in words:
        raise CaseError(f"{where} = {value!r} is not allowed; choose one of "
                        + ", ".join(repr(c) for c in words))
    return value


def merge(base: dict[str, dict[str, Any]], data: dict[str, Any], source: str) -> None:
    """Check the keys and types of ``data`` (section -> key -> value) and write them into
    ``base``."""
    keys = _keys()
    for section, values in data.items():
        if section not in _SECTIONS:
            raise CaseError(f"unknown section [{section}] in {source}; allowed: "
                            + ", ".join(_SECTIONS))
        if not isinstance(values, dict):
            raise CaseError(f"[{section}] in {source} must be a table of keys")
        for name, value in values.items():
            if (section, name) not in keys:
                raise CaseError(f"unknown key {section}.{name} in {source}; allowed in "
                                f"[{section}]: " + ", ".join(DEFAULTS[section]))
            base[section][name] = _check_type(keys[(section, name)], value)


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


def lattice_length(length: float, dp: float) -> float:
    """The flume length actually built for a requested ``length`` [m]: the nearest whole number
    of dp columns (at least one), ``length`` itself when it already is one (to 1e-9)."""
    columns = max(1, round(length / dp))
    return length if abs(columns * dp - length) <= 1e-9 * length else columns * dp


#: The cost and size of one particle, for the estimates made before anything is built: the
#: flume's effects on one thread, measured on the default case H50s2ks10(4)-quick (750
#: particles, 17982 steps in 13.5 s; README, quick start; 1e5 particles run at 0.9-1.4 M
#: particle-steps/s on 1-2 threads, benchmarks/results/bench_step.md), and about 1 kB of
#: memory per particle (the engine's fields, its neighbour list and grid and the arrays the
#: flume is built from, with a margin).
SECONDS_PER_PARTICLE_STEP = 13.5 / (750 * 17982)
BYTES_PER_PARTICLE = 1024
#: A run of more steps than this is refused as a mistyped value (years of CPU).
MAX_STEPS = 1e9


@dataclass(frozen=True)
class Estimate:
    """The size and cost of a case, estimated before any particle is built."""

    fluid: int
    wall: int
    c0: float
    dt: float
    steps: float
    memory_bytes: float
    wall_hours: float  # on one thread

    @property
    def particles(self) -> int:
        return self.fluid + self.wall


def estimate(case: Case) -> Estimate:
    """Particle counts, sound speed, time step, steps, memory and wall time of a case."""
    f, n, fl = case.flow, case.numerics, case.flume
    length = lattice_length(fl.length_H * f.H, n.dp)
    columns = max(1, round(length / n.dp))
    rows = max(1, round(f.H / n.dp))
    extra = 0 if fl.mode == "periodic" else math.ceil(2 * n.h_over_dp)
    fluid = columns * rows
    wall = (columns + 2 * extra) * fl.wall_layers
    u_surface = float(theory.log_law(f.H, f.H, f.s, f.ks, g=f.g, nu=f.nu))
    c0 = float(n.c0) if isinstance(n.c0, float) else 10.0 * max(1.3 * u_surface, math.sqrt(f.g * f.H))
    h = n.h_over_dp * n.dp
    # Monaghan & Kos acoustic limit and Morris et al.'s viscous limit (physics.md §4.4)
    dt = min(n.cfl * h / c0, 0.125 * h * h / f.nu)
    steps = case.run.end_time / dt
    particles = fluid + wall
    return Estimate(fluid, wall, c0, dt, steps, float(particles) * BYTES_PER_PARTICLE,
                    steps * particles * SECONDS_PER_PARTICLE_STEP / 3600.0)


def _machine_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return math.inf


def _bad(key: str, value: Any, allowed: str) -> CaseError:
    return CaseError(f"{key} = {value!r} is not allowed: {allowed}")


def _validate_engine(case: Case) -> None:
    """The engine's ranges (``Config.validate``) of the keys the case sets, reported under
    the case key."""
    n = case.numerics
    engine_to_case = {str(k.engine): k for k in _keys().values() if k.engine is not None}
    cfg = _core.Config()
    cfg.dp = n.dp
    cfg.c0 = 1.0  # stands for c0 = "auto", which the flume derives (always positive)
    for k in engine_to_case.values():
        value = getattr(getattr(case, k.section), k.name)
        if value == AUTO or k.engine == "bed":  # bed: its rules need the flume (validate())
            continue
        if k.engine == "h":  # the engine checks h against dp
            value = n.h_over_dp * n.dp
        setattr(cfg, str(k.engine), value)
    cfg.nu0 = case.flow.nu
    cfg.rho0 = case.flow.rho0
    cfg.depth = case.flow.H
    try:
        cfg.validate()
    except ValueError as err:
        msg = str(err)
        engine_key = msg.split(" ", 1)[0]
        key = engine_to_case.get(engine_key)
        if key is None:
            raise CaseError(msg) from None
        value = getattr(getattr(case, key.section), key.name)
        detail = msg.split("is not allowed:", 1)[-1].strip()
        raise _bad(key.path, value, f"{detail} (engine key {engine_key})") from None


def validate(case: Case) -> None:
    """Case-level rules and the engine's ranges, checked before any particle is built
    (raises CaseError)."""
    f, n, fl, r, t = case.flow, case.numerics, case.flume, case.run, case.turbulence
    H, dp = f.H, n.dp
    if not H > 0:
        raise _bad("flow.H", H, "the depth must be positive [m]")
    if not 1e-5 <= f.s < 0.1:
        raise _bad("flow.s", f.s, "the slope must lie in [1e-5, 0.1) (the paper's flumes: "
                   "0.001-0.004)")
    if f.ks < 0:
        raise _bad("flow.ks", f.ks, "the roughness must be >= 0 [m]")
    if f.ks == 0:
        raise _bad("flow.ks", f.ks, "a roughness > 0 is needed by the log law (use 5e-5 for smooth)")
    if f.ks >= H:
        raise _bad("flow.ks", f.ks, f"the roughness must be smaller than the depth H = {H:g} m")
    if not 0.1 <= f.g <= 100:
        raise _bad("flow.g", f.g, "gravity must lie in [0.1, 100] m/s^2 (9.81 on Earth)")
    if not 1e-9 <= f.nu <= 1e-2:
        raise _bad("flow.nu", f.nu, "must lie in [1e-9, 1e-2] m^2/s (water: 1e-6)")
    if not 1 <= f.rho0 <= 1e5:
        raise _bad("flow.rho0", f.rho0, "must lie in [1, 1e5] kg/m^3 (water: 1000)")
    if not dp > 0:
        raise _bad("numerics.dp", dp, "the particle spacing must be positive [m]")
    if dp >= H / 4:
        raise _bad("numerics.dp", dp, f"dp must be below H/4 = {H / 4:g} m (at least 4 particles over the depth)")
    if n.c0 != AUTO and not float(n.c0) > 0:
        raise _bad("numerics.c0", n.c0, "must be positive or 'auto'")
    _validate_engine(case)
    if isinstance(n.c0, float):
        u_max = float(theory.log_law(H, H, f.s, f.ks, g=f.g, nu=f.nu))
        if n.c0 < 10 * u_max:
            raise _bad("numerics.c0", n.c0, f"must be at least 10 times the expected maximum speed "
                       f"u(H) = {u_max:.4g} m/s (log law), i.e. >= {10 * u_max:.4g} m/s, to keep the "
                       "density within about 1 %")
        auto = 10.0 * max(1.3 * u_max, math.sqrt(f.g * H))
        if n.c0 > 10 * auto:
            raise _bad("numerics.c0", n.c0, f"more than 10 times the automatic sound speed "
                       f"{auto:.4g} m/s: the time step would shrink as much for no accuracy")
    for key in ("cs", "ci"):
        if getattr(t, key) > 1:
            raise _bad(f"turbulence.{key}", getattr(t, key), "must be at most 1 (Smagorinsky "
                       "constants are about 0.1-0.2, Yoshizawa's 0.0066)")
    U_log = theory.depth_mean_velocity(H, f.s, f.ks, g=f.g, nu=f.nu)
    if isinstance(fl.ghost_velocity, float) and abs(fl.ghost_velocity) > VELOCITY_BOUND * U_log:
        raise _bad("flume.ghost_velocity", fl.ghost_velocity, f"|u_g| must be at most {VELOCITY_BOUND:g} times the "
                   f"log-law depth mean U = {U_log:.4g} m/s (calibrated values lie within "
                   "+-0.3 U)")
    if isinstance(fl.buffer_velocity, float) and fl.buffer_velocity > VELOCITY_BOUND * U_log:
        raise _bad("flume.buffer_velocity", fl.buffer_velocity, f"must be at most {VELOCITY_BOUND:g} times the "
                   f"log-law depth mean U = {U_log:.4g} m/s")
    if t.model != "none" and n.viscosity != "laminar":
        raise CaseError(
            f"unsupported effect combination: numerics.viscosity = {n.viscosity!r} with "
            f"turbulence.model = {t.model!r}; the SPS stress is added to the laminar term, so "
            "a turbulence model needs viscosity = 'laminar' (supported: laminar with any model; "
            "laminar, artificial or none with model = 'none')")
    if fl.bed == "wall_function":
        if not 0 < fl.wall_function_height < 1:
            raise _bad("flume.wall_function_height", fl.wall_function_height,
                       "the reference height must lie inside the flow, 0 < y_r/H < 1")
        if not 0 < fl.wall_function_band < fl.wall_function_height:
            raise _bad("flume.wall_function_band", fl.wall_function_band,
                       "the band's half-width must be positive and below y_r "
                       f"(flume.wall_function_height = {fl.wall_function_height:g}): the band "
                       "would reach into the bed")
        if fl.wall_function_height + fl.wall_function_band > 1:
            raise _bad("flume.wall_function_band", fl.wall_function_band,
                       "the band must lie inside the flow: y_r + b <= 1 (in H)")
        if 2 * fl.wall_function_band * H < dp:
            raise _bad("flume.wall_function_band", fl.wall_function_band,
                       f"the band must hold a particle row: 2 b >= dp = {dp / H:.4g} H")
        if not 0 < fl.wall_function_spacing <= fl.length_H:
            raise _bad("flume.wall_function_spacing", fl.wall_function_spacing,
                       f"the node spacing must lie in (0, length_H = {fl.length_H:g}] H")
        if not (math.isfinite(fl.wall_function_response) and fl.wall_function_response > 0):
            raise _bad("flume.wall_function_response", fl.wall_function_response,
                       "must be positive [s]")
        if not (math.isfinite(fl.wall_function_filter) and fl.wall_function_filter >= 0):
            raise _bad("flume.wall_function_filter", fl.wall_function_filter,
                       "must be >= 0 [s] (0: no filter)")
        if n.wall_pressure != "dbc" or n.no_slip != "prescribed":
            raise CaseError("flume.bed = 'wall_function' replaces the bed's shear terms; it "
                            "needs numerics.wall_pressure = 'dbc' and numerics.no_slip = "
                            "'prescribed'")
    if fl.wall_layers < 3:
        raise _bad("flume.wall_layers", fl.wall_layers, "at least 3 layers are needed to fill the kernel support 2h = 3 dp")
    if not fl.length_H > 0:
        raise _bad("flume.length_H", fl.length_H, "must be positive")
    support = 2 * n.h_over_dp * dp
    built = lattice_length(fl.length_H * H, dp)
    # 3 cells of at least one support across the period (the margin keeps floor(L / 2h) = 3
    # safe from rounding when L is exactly three supports).
    if fl.mode == "periodic" and built < 3 * support * (1 + 1e-9):
        raise _bad("flume.length_H", fl.length_H, f"the periodic flume built {built:.6g} m long "
                   f"(a whole number of dp columns) must hold 3 kernel supports of 2h = "
                   f"{support:.6g} m ({3 * support:.6g} m)")
    if fl.mode == "buffers" and fl.buffer_width_dp * dp < support - 1e-12:
        raise _bad("flume.buffer_width_dp", fl.buffer_width_dp, f"buffers must be at least the kernel support 2h = {2 * n.h_over_dp:g} dp wide")
    if fl.mode == "buffers" and built < 2 * fl.buffer_width_dp * dp + H:
        raise _bad("flume.length_H", fl.length_H, f"a buffered flume must be at least its two "
                   f"buffers (2 x {fl.buffer_width_dp:g} dp = {2 * fl.buffer_width_dp * dp:.4g} m) "
                   f"plus H long, {2 * fl.buffer_width_dp * dp + H:.4g} m (flume.buffer_width_dp)")
    if isinstance(fl.buffer_velocity, float) and fl.buffer_velocity < 0:
        raise _bad("flume.buffer_velocity", fl.buffer_velocity, "must be >= 0 or 'auto'")
    if not 0 <= fl.buffer_bed_hold_H <= fl.length_H - 2 * fl.buffer_width_dp * dp / H:
        raise _bad("flume.buffer_bed_hold_H", fl.buffer_bed_hold_H,
                   "must lie in [0, the length between the buffers] (H)")
    if not 0 <= fl.buffer_bed_ramp_H <= fl.length_H:
        raise _bad("flume.buffer_bed_ramp_H", fl.buffer_bed_ramp_H,
                   f"must lie in [0, flume.length_H = {fl.length_H:g}] (H)")
    if not r.end_time > 0:
        raise _bad("run.end_time", r.end_time, "must be positive [s]")
    if not 0 <= r.spinup < r.end_time:
        raise _bad("run.spinup", r.spinup, f"must lie in [0, end_time = {r.end_time})")
    for key in ("sample_interval", "output_interval", "checkpoint_interval",
                "checkpoint_wall_seconds"):
        if not getattr(r, key) > 0:
            raise _bad(f"run.{key}", getattr(r, key), "must be positive [s]")
    if r.check_every < 1:
        raise _bad("run.check_every", r.check_every, "must be an integer >= 1 [steps]")
    if not 0 < r.density_band < 1:
        raise _bad("run.density_band", r.density_band, "must lie in (0, 1)")
    if not 0 < r.dt_collapse < 1:
        raise _bad("run.dt_collapse", r.dt_collapse, "must lie in (0, 1)")
    if r.threads < 0:
        raise _bad("run.threads", r.threads, "must be an integer >= 0 (0 = all cores)")
    if fl.buffer_control != "velocity" and fl.mode != "buffers":
        raise _bad("flume.buffer_control", fl.buffer_control, "controls the buffers of a "
                   "buffered flume (flume.mode = buffers)")
    shape = fl.buffer_shape
    if fl.buffer_profile == "measured":
        if fl.mode != "buffers":
            raise _bad("flume.buffer_profile", fl.buffer_profile, "shapes the buffers of a "
                       "buffered flume (flume.mode = buffers)")
        if (len(shape) < 2 or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                      and v >= 0 for v in shape) or not sum(shape) > 0):
            raise _bad("flume.buffer_shape", shape, "buffer_profile = measured needs at least "
                       "two finite velocities >= 0, not all 0, at equally spaced heights from "
                       "the bed to H (`sphflume buffer-shape RUN.h5` prints a periodic run's)")
    elif shape:
        raise _bad("flume.buffer_shape", shape, f"is read only with flume.buffer_profile = "
                   f"measured (it is {fl.buffer_profile})")
    if not fl.buffer_discharge_filter > 0:
        raise _bad("flume.buffer_discharge_filter", fl.buffer_discharge_filter,
                   "must be positive [s]")
    lw = fl.level_window
    if lw:
        if fl.mode != "buffers":
            raise _bad("flume.level_window", lw, "levels a buffered flume (flume.mode = "
                       "buffers); a periodic flume's gauges read its fill, H")
        si = r.sample_interval
        if len(lw) != 2 or not 0 <= lw[0] < lw[1] <= r.spinup - si + 1e-12:
            raise _bad("flume.level_window", lw, f"must be [t0, t1] with 0 <= t0 < t1 <= "
                       f"run.spinup - run.sample_interval = {r.spinup - si:g} s (the top-up "
                       "comes at the first sample at or after t1, before the averaging)")
        # A sample due at k * sample_interval comes at the first step end at or after it, so
        # two due in [t0, t1) guarantee one that the window counts.
        first = math.ceil(lw[0] / si - _WINDOW_SLACK)
        if (first + 1) * si >= lw[1] - 1e-12:
            raise _bad("flume.level_window", lw, f"holds fewer than two gauge samples (every "
                       f"run.sample_interval = {si:g} s)")
    xw = r.x_window_H
    if isinstance(xw, list) and (len(xw) != 2 or not 0 <= xw[0] < xw[1] <= fl.length_H):
        raise _bad("run.x_window_H", xw, f"must be [x0, x1] with 0 <= x0 < x1 <= length_H = {fl.length_H}")
    if isinstance(xw, list) and (xw[1] - xw[0]) * H < 2 * dp:
        raise _bad("run.x_window_H", xw, f"the profile window must be at least 2 dp = "
                   f"{2 * dp / H:.4g} H wide")
    if not r.station_width_H * H >= 2 * dp:
        raise _bad("run.station_width_H", r.station_width_H, f"a station's window must be at "
                   f"least 2 dp = {2 * dp / H:.4g} H wide")
    st = r.stations_H
    if isinstance(st, list) and not all(
            x - r.station_width_H / 2 >= 0 and x + r.station_width_H / 2 <= fl.length_H
            for x in st):
        raise _bad("run.stations_H", st, f"every station's window (centre +- station_width_H/2 "
                   f"= {r.station_width_H / 2:g} H) must lie within [0, length_H = "
                   f"{fl.length_H}]")
    gauges = r.gauges_H
    if isinstance(gauges, list) and not gauges:
        raise _bad("run.gauges_H", gauges, "give at least one gauge position (or 'auto')")
    if isinstance(gauges, list) and not all(0 <= g <= fl.length_H for g in gauges):
        raise _bad("run.gauges_H", gauges, f"gauges must lie within [0, length_H = {fl.length_H}]")
    # Samples are taken at k * sample_interval; the averaging window needs at least one.
    if math.floor(r.end_time / r.sample_interval + 1e-9) * r.sample_interval < r.spinup - 1e-12:
        raise _bad("run.sample_interval", r.sample_interval, f"no sample would fall in the "
                   f"averaging window [run.spinup = {r.spinup:g}, run.end_time = {r.end_time:g}] s")
    if r.warn_particles < 1:
        raise _bad("run.warn_particles", r.warn_particles, "must be >= 1")
    if not r.warn_wall_hours > 0:
        raise _bad("run.warn_wall_hours", r.warn_wall_hours, "must be positive [h]")
    _check_size(case)


def _check_size(case: Case) -> None:
    """Refuse a case too large for this machine or too long to mean anything."""
    est = estimate(case)
    keys = "flow.H, numerics.dp, flume.length_H and flume.wall_layers"
    memory = _machine_memory()
    if est.memory_bytes > memory:
        raise CaseError(f"the flume would hold {est.particles:.4g} particles, about "
                        f"{est.memory_bytes / 1e9:.3g} GB, beyond this machine's "
                        f"{memory / 1e9:.3g} GB of memory: reduce {keys}")
    if est.steps > MAX_STEPS:
        raise CaseError(f"the run would take about {est.steps:.3g} steps (dt = {est.dt:.3g} s for "
                        f"run.end_time = {case.run.end_time:g} s), more than {MAX_STEPS:g}: check "
                        "run.end_time, numerics.c0, numerics.dp and numerics.cfl")


def resolved_sps_form(case: Case) -> str:
    """turbulence.sps_form with "auto" resolved: the eddy-Laplacian form for the wall
    function's bed (its evidence, README: Wall function) and for the ghost-velocity bed at
    flume.ghost_velocity = "auto" (the eddy form's fitted formula, made from wall-function
    runs with that form, README: held-out evidence); the stress form for the ghost-velocity
    bed at a given u_g (every calibrated u_g, committed case and grid was made with it)."""
    form = case.turbulence.sps_form
    if form != AUTO:
        return form
    if case.flume.bed == "wall_function" or case.flume.ghost_velocity == AUTO:
        return "eddy_laplacian"
    return "stress"


def with_resolved_sps_form(case: Case) -> Case:
    """The case with turbulence.sps_form resolved (a copy if it was "auto"). Case hashes and
    run reuse compare cases in this form, so that a run stored with the form written out
    (as every run before "auto" was: sps_form = "stress") is the same case as the "auto"
    that resolves to it, and a wall-function run of the stress form is not."""
    form = resolved_sps_form(case)
    return case if form == case.turbulence.sps_form else case.replace(turbulence={"sps_form": form})


def warnings_for(case: Case) -> list[str]:
    """Physically doubtful but legal settings."""
    out = []
    f, n, fl = case.flow, case.numerics, case.flume
    dy = theory.OFFSET_FRACTION * f.ks
    if dy >= n.dp:
        out.append(
            f"0.25 ks = {dy * 1e3:g} mm >= dp = {n.dp * 1e3:g} mm: the paper's small-scale "
            "roughness condition (0.25 ks < dp) is broken; the first fluid layer lies inside the "
            "roughness layer"
        )
    fr = theory.froude_number(f.H, f.s, f.ks, g=f.g, nu=f.nu)
    if fr > 1:
        out.append(f"supercritical flow: Fr = {fr:.2f} > 1 (log-law estimate)")
    est = estimate(case)
    if est.particles > case.run.warn_particles:
        out.append(f"{est.particles} particles (about {est.memory_bytes / 1e9:.2g} GB), above "
                   f"run.warn_particles = {case.run.warn_particles}")
    if est.wall_hours > case.run.warn_wall_hours:
        out.append(f"about {est.steps:.3g} steps of {est.particles} particles: an estimated "
                   f"{est.wall_hours:.3g} h on one thread, above run.warn_wall_hours = "
                   f"{case.run.warn_wall_hours:g} h")
    # Measured on H50s2ks10, 50 H, u_g = -0.025 m/s: with the plug the runs at H/dp = 10 and
    # 12.5 finish, those at H/dp = 16.7 and 25 stop on the density check at t = 6.2 and 3.3 s.
    # The plug meets near-bed fluid almost at rest just past the inflow buffer and is thrown
    # upward there; the bed column under that corner compresses without bound.
    # Holding the bed 1 H past the inflow buffer at the hydrostatic state (buffers.hpp) let
    # H/dp = 25 run the full 8 s with the plug.
    if (fl.mode == "buffers" and fl.buffer_profile == "uniform" and f.H / n.dp > 15
            and fl.buffer_bed_hold_H == 0):
        out.append(
            f"buffers with the uniform plug at H/dp = {f.H / n.dp:.1f} > 15: in "
            "H50s2ks10 the plug stopped on the density check next to the inflow buffer at "
            "H/dp = 16.7 and 25 (t = 6.2 and 3.3 s); flume.buffer_bed_hold_H = 1 ran the "
            "full 8 s at H/dp = 25 (flume.buffer_profile = \"log_law\" also runs there)")
    return out


def _from_dict(data: dict[str, dict[str, Any]]) -> Case:
    case = Case(**{sec: cls(**data[sec]) for sec, cls in _SECTIONS.items()})
    validate(case)
    return case


def _defaults() -> dict[str, dict[str, Any]]:
    return Case().to_dict()


def load(source: str | Path | None = None, overrides: list[str] | None = None) -> Case:
    """Resolve a case from a TOML file, a paper-style name, or the defaults (None)."""
    data = _defaults()
    if source is not None:
        src = str(source)
        path = Path(src)
        if src.endswith(".toml") or path.exists():
            parsed = tomllib.loads(_read_case_file(path, src))
            merge(data, parsed, src)
            if not data["case"]["name"]:
                data["case"]["name"] = path.stem
        else:
            named = parse_name(src)
            for key in ("H", "s", "ks"):
                data["flow"][key] = named[key]
            if "dp" in named:
                data["numerics"]["dp"] = named["dp"]
            data["case"]["name"] = src
    for text in overrides or []:
        section, key, value = parse_override(text)
        merge(data, {section: {key: value}}, f"--set {text}")
    case = _from_dict(data)
    if not case.name:
        f = case.flow
        try:
            name = make_name(f.H, f.s, f.ks, case.numerics.dp)
        except CaseError:  # a slope that is not a whole number of thousandths
            name = f"H{f.H * 1e3:g}mm_s{f.s:g}_ks{f.ks * 1e3:g}mm_dp{case.numerics.dp * 1e3:g}mm"
        case = dataclasses.replace(case, case=CaseInfo(name=name))
    return case


def _read_case_file(path: Path, src: str) -> str:
    """The text of a case file, with one message naming the file for whatever is wrong."""
    if not path.exists():
        raise CaseError(f"case file {src!r} does not exist")
    if path.is_dir():
        raise CaseError(f"case file {src!r} is a directory; give a TOML file or a paper-style name")
    if not path.is_file():
        raise CaseError(f"case file {src!r} is not a regular file (a device or a pipe)")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise CaseError(f"case file {src!r} cannot be read: {err.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise CaseError(f"case file {src!r} is not UTF-8 text (byte {err.start}); TOML files "
                        "are UTF-8") from None
    if "\x00" in text:
        raise CaseError(f"case file {src!r} holds NUL bytes: not a TOML text file")
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CaseError(f"case file {src!r} is not valid TOML: {err}") from None
    return text


def loads(text: str, source: str = "<case>") -> Case:
    """Resolve a case from TOML text (as stored in a run or checkpoint file)."""
    data = _defaults()
    try:
        parsed = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CaseError(f"{source} is not valid TOML: {err}") from None
    merge(data, parsed, source)
    return _from_dict(data)


def dumps(case: Case) -> str:
    """TOML text of a case (round-trips through :func:`load`)."""
    import tomli_w

    return tomli_w.dumps(case.to_dict())


def template() -> str:
    """A commented case file with every key at its default, generated from the schema."""
    import tomli_w

    lines = ["# sphflume case file. Every key is optional; shown values are the defaults.", ""]
    for sec, keys in schema().items():
        lines.append(f"[{sec}]")
        for k in keys:
            text = tomli_w.dumps({k.name: k.default}).strip()
            comment = k.doc + (f" [{k.unit}]" if k.unit else "")
            words = k.words()
            if words:
                comment += "; one of " + " | ".join(words)
            lines.append(f"{text}  # {comment}")
        lines.append("")
    return "\n".join(lines)
