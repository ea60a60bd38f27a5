"""Running a flume case: build, then a short loop (advance, sample, hooks, checkpoint, check),
then the averaged results.

Data flow one way: a resolved case -> :func:`sphflume.flume.scene_from_case` -> a
:class:`~sphflume.simulation.Simulation` -> :func:`run_case` (with sample hooks, the run
writer and checkpoints of :mod:`sphflume.output`) -> :class:`RunResult`. Nothing here knows
the command line: errors are raised as :class:`RunFailed`, :class:`RunInterrupted` or
``ValueError`` (bad input), and the CLI maps them to exit codes.
"""

from __future__ import annotations

import fcntl
import hashlib
import math
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from sphflume import __version__, _core, diagnostics, probes, theory
from sphflume import case as case_mod
from sphflume.case import Case
from sphflume.flume import (
    gauge_positions,
    ghost_velocity_estimate,
    scene_from_case,
    station_windows,
    x_window,
)
from sphflume.level import DischargeHook, LevelHook
from sphflume.output import (
    CheckpointError,
    RunWriter,
    list_checkpoints,
    read_checkpoint,
    write_checkpoint,
)
from sphflume.output.hdf5 import FRAME_FIELDS
from sphflume.scenes import Scene
from sphflume.simulation import Simulation, config_dict, set_threads

#: The embedded default case of ``sphflume run`` with no argument: the paper's validation
#: condition H50s2ks10 at dp = 4 mm in a periodic flume 4 H long, 3 s simulated (about a
#: minute on 2 cores), profiles averaged over the last second.
DEFAULT_CASE_OVERRIDES = [
    "case.name='H50s2ks10(4)-quick'",
    "run.end_time=3.0",
    "run.spinup=2.0",
    "run.output_interval=1.0",
]


class RunFailed(RuntimeError):
    """A diagnostic check failed; the message says what, where and when."""


class RunInterrupted(RuntimeError):
    """SIGINT or SIGTERM: the current step was finished and a checkpoint written."""


def case_hash(case: Case) -> str:
    """SHA-256 of a case's TOML with run.threads and run.adaptive_threads left out (the
    thread count does not change the result; the key adaptive_threads is dropped, so that
    the runs made before it existed keep their hash) and turbulence.sps_form resolved
    (case.with_resolved_sps_form): what checkpoints and run files carry to tell their case."""
    import tomli_w

    same = case_mod.with_resolved_sps_form(case).replace(run={"threads": 0}).to_dict()
    same["run"].pop("adaptive_threads", None)
    return hashlib.sha256(tomli_w.dumps(same).encode()).hexdigest()


class _FolderLock:
    """An exclusive lock on a run folder (``.lock``, flock): a second run into the same folder
    is refused before it touches anything, with the pid of the one that holds it."""

    def __init__(self, folder: Path, *, create: bool) -> None:
        self.folder = folder
        if create:
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise ValueError(f"output folder {str(folder)!r} cannot be created: {err}") from None
        elif not folder.is_dir():
            raise ValueError(f"run folder {str(folder)!r} does not exist")
        if not os.access(folder, os.W_OK):
            raise ValueError(f"output folder {str(folder)!r} is not writable")
        path = folder / ".lock"
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self.fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(self.fd)
            raise ValueError(f"output folder {str(folder)!r} is in use by another run (pid "
                             f"{holder}); wait for it to end or choose another folder") from None
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        if self.fd >= 0:
            os.ftruncate(self.fd, 0)
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = -1


@dataclass
class Sample:
    """What the probes measured at one sample time (handed to every hook)."""

    time: float
    snapshot: dict[str, np.ndarray]  # fluid-particle arrays (probes.snapshot), copies
    in_window: np.ndarray  # mask of those particles inside the profile's x-window
    gauge_x: list[float]  # gauge positions [m]
    gauges: np.ndarray  # water depth at each gauge [m] (NaN: no water)
    depth_mean_u: float  # mean u of the particles in the x-window [m/s]
    # The wall function's u_tau at each of its nodes [m/s] (flume.bed = wall_function), else None.
    bed_friction_velocity: np.ndarray | None = None
    bed_stress: np.ndarray | None = None  # and its law-of-the-wall bed stress [Pa]
    bed_ghost_velocity: np.ndarray | None = None  # ghost form: u_g of each node [m/s]


class SampleHook(Protocol):
    """Sees the simulation at every sample time and may change it (a controller is a hook).

    ``name`` is the checkpoint group that holds its ``state()``; ``load_state`` continues it
    on resume.
    """

    name: str

    def on_sample(self, sim: Simulation, sample: Sample) -> None: ...

    def state(self) -> dict[str, Any]: ...

    def load_state(self, state: dict[str, Any]) -> None: ...


@dataclass
class RunResult:
    case: Case
    profiles: dict[str, np.ndarray]
    errors: dict[str, float]
    gauges_mean: np.ndarray
    gauge_x: list[float]
    depth_mean_u: float
    wall_seconds: float
    steps: int
    particles: int
    fluid: int
    path: Path | None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Loop:
    """Everything of a run besides the engine state that a checkpoint must hold."""

    next_sample: float = 0.0
    next_frame: float = 0.0
    next_checkpoint: float = 0.0
    gauge_rows: list[np.ndarray] = field(default_factory=list)
    umean_series: list[float] = field(default_factory=list)
    sample_times: list[float] = field(default_factory=list)
    bed_rows: list[np.ndarray] = field(default_factory=list)  # wall function: u_tau per node
    # Wall time of the run's earlier segments (before the resume this one started from), and
    # when this segment started: a resumed run reports the wall time of all its steps.
    wall_before: float = 0.0
    segment_start: float = field(default_factory=time.perf_counter)
    segment_first_step: int = 0  # the step count this segment started from

    def wall_seconds(self) -> float:
        return self.wall_before + (time.perf_counter() - self.segment_start)

    def state(self) -> dict[str, Any]:
        rows = np.asarray(self.gauge_rows, dtype=float).reshape(len(self.gauge_rows), -1)
        st = {"next_sample": self.next_sample, "next_frame": self.next_frame,
              "next_checkpoint": self.next_checkpoint, "gauge_rows": rows,
              "umean_series": np.asarray(self.umean_series, dtype=float),
              "sample_times": np.asarray(self.sample_times, dtype=float),
              "wall_seconds": self.wall_seconds()}
        if self.bed_rows:
            st["bed_rows"] = np.asarray(self.bed_rows, dtype=float)
        return st

    @classmethod
    def from_state(cls, st: dict[str, Any]) -> _Loop:
        return cls(float(st["next_sample"]), float(st["next_frame"]),
                   float(st["next_checkpoint"]), list(np.asarray(st["gauge_rows"])),
                   [float(x) for x in st["umean_series"]],
                   [float(x) for x in st["sample_times"]],
                   list(np.asarray(st["bed_rows"])) if "bed_rows" in st else [],
                   wall_before=float(st.get("wall_seconds", 0.0)))


class _Progress:
    """tqdm bar on a terminal, plain log lines in batch."""

    def __init__(self, end: float, quiet: bool, t_start: float = 0.0, steps_start: int = 0) -> None:
        # A resumed run starts at t_start after steps_start steps: rate and ETA count from there.
        self.end, self.quiet = end, quiet
        self.t_start, self.steps_start = t_start, steps_start
        self.tty = sys.stderr.isatty() and not quiet
        self.bar: Any = None
        self.t0 = time.perf_counter()
        self.last_log = -1.0
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=end, unit="s", desc="simulated", bar_format=(
                "{desc} {n:.3f}/{total:.3f} s |{bar}| {elapsed}<{remaining} {postfix}"))

    def update(self, t: float, steps: int) -> None:
        wall = time.perf_counter() - self.t0
        rate = (steps - self.steps_start) / wall if wall > 0 else 0.0
        if self.bar is not None:
            self.bar.n = min(t, self.end)
            self.bar.set_postfix_str(f"{rate:.0f} steps/s")
        elif not self.quiet and (wall - self.last_log >= 30 or t >= self.end):
            self.last_log = wall
            done = t - self.t_start
            eta = max(0.0, wall / done * (self.end - t)) if done > 0 else float("nan")
            print(f"t = {t:.3f}/{self.end:g} s, {steps} steps, {rate:.0f} steps/s, "
                  f"wall {wall:.0f} s, ETA {eta:.0f} s", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _StopFlag:
    """SIGINT/SIGTERM set a flag that the run loop reads between chunks of steps."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def _handler(self, signum: int, _frame: Any) -> None:
        self.signal = signum

    @contextmanager
    def installed(self) -> Iterator[_StopFlag]:
        old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old[sig] = signal.signal(sig, self._handler)
        try:
            yield self
        finally:
            for sig, handler in old.items():
                signal.signal(sig, handler)


def wait_policy() -> str:
    """How the engine's OpenMP threads wait at a barrier, as the runtime read it at load
    (sphflume/__init__.py sets the default unless the user set either variable)."""
    policy = os.environ.get("OMP_WAIT_POLICY", "unset")
    spin = os.environ.get("GOMP_SPINCOUNT")
    return f"OMP_WAIT_POLICY={policy}" + (f", GOMP_SPINCOUNT={spin}" if spin else "")


def describe(case: Case, scene: Scene, sim: Simulation | None = None) -> list[str]:
    d = scene.meta["derived"]
    lines = [f"case {case.case.name}: H = {case.flow.H} m, s = {case.flow.s}, "
             f"ks = {case.flow.ks} m, dp = {case.numerics.dp} m, "
             f"{case.flume.mode} flume {case.flume.length_H:g} H long"]
    built = scene.meta["length"]
    if abs(built - case.flume.length_H * case.flow.H) > 1e-9 * built:
        lines[0] += (f" (built {built * 1e3:g} mm = {built / case.flow.H:.4g} H: a whole "
                     f"number of dp columns, {round(built / case.numerics.dp)})")
    lines += ["  " + s for s in d.lines()]
    lines.append(f"  particles: {scene.n_fluid} fluid + {scene.n_wall} bed = {scene.n_fluid + scene.n_wall}")
    fl = case.flume
    if fl.bed == "wall_function":
        H = case.flow.H
        offset = theory.OFFSET_FRACTION * case.flow.ks if fl.wall_function_offset else 0.0
        lo = fl.wall_function_height - fl.wall_function_band
        hi = fl.wall_function_height + fl.wall_function_band
        form = (f"the nodes' ghost velocity (from {float(scene.meta['ghost_velocity']):+.4f} m/s, "
                f"response {fl.wall_function_response:g} s)"
                if fl.wall_function_form == "ghost_velocity"
                else "a force on the near-bed fluid (bed shear terms off)")
        lines.append(f"  bed: wall function, law of the wall over the band {lo:g}-{hi:g} H "
                     f"({lo * H * 1e3:.1f}-{hi * H * 1e3:.1f} mm; offset {offset * 1e3:.2f} mm), "
                     f"nodes every {fl.wall_function_spacing:g} H, filter "
                     f"{fl.wall_function_filter:g} s; stress through {form}")
    else:
        u_g = float(scene.meta["ghost_velocity"])  # the value used ("auto": resolved)
        if fl.ghost_velocity == case_mod.AUTO:
            _, err = ghost_velocity_estimate(case)
            lines.append(f"  bed: ghost velocity u_g = auto: {u_g:+.4f} m/s +- {err:.4f} from "
                         f"the {case_mod.resolved_sps_form(case)} SPS form's fitted formula "
                         f"(u_g/u* = {u_g / d.u_star:.3f})")
        else:
            lines.append(f"  bed: ghost velocity u_g = {fl.ghost_velocity} m/s "
                         f"(u_g/u* = {u_g / d.u_star:.3f})")
    if case.flume.mode == "buffers":
        ub = scene.meta["buffer_velocity"] if sim is None else sim.buffer_velocity
        shape = {"uniform": "uniform",
                 "log_law": "log-law shape, depth mean U_buf",
                 "measured": f"measured shape (flume.buffer_shape, {len(case.flume.buffer_shape)} "
                             "heights), depth mean U_buf"}[case.flume.buffer_profile]
        lines.append(f"  buffer velocity U_buf = {ub:.4f} m/s ({shape})")
        if case.flume.buffer_control == "discharge":
            lines.append(f"  buffer control: discharge, the buffers carry U_buf H = "
                         f"{float(scene.meta['buffer_velocity']) * case.flow.H * 1e3:.4f} "
                         "l/s per m at whatever depth they hold (flume.buffer_control)")
        if case.flume.buffer_bed_ramp_H > 0 and case.flume.bed == "ghost_velocity":
            lines.append(f"  bed under the inflow buffer at the buffer's near-bed velocity, "
                         f"ramped to u_g over {case.flume.buffer_bed_ramp_H:g} H past it")
        if case.flume.buffer_bed_hold_H > 0:
            lines.append(f"  bed held at the hydrostatic state {case.flume.buffer_bed_hold_H:g} H "
                         "past the inflow buffer")
        lw = case.flume.level_window
        if lw:
            lines.append(f"  level: the water topped up at {lw[1]:g} s so that the gauges' mean "
                         f"over {lw[0]:g}-{lw[1]:g} s reads H (flume.level_window)")
    t = case.turbulence
    if t.model != "none":
        when = ("lagged: tau of the previous force evaluation, one pair pass each"
                if t.stress_update == "lagged"
                else "current: tau from a strain-rate pass before each force evaluation")
        lines.append(f"  turbulence: {t.model} SPS stress, {when} (turbulence.stress_update)")
        sps_form = case_mod.resolved_sps_form(case)
        form = ("the divergence of tau" if sps_form == "stress"
                else "nu_t in the laminar term's compact operator")
        how = f"{t.sps_form} -> {sps_form}" if t.sps_form != sps_form else sps_form
        lines.append(f"  SPS momentum term: {form} (turbulence.sps_form = {how})")
    loop = ("symmetric: each fluid pair once, its terms to both particles"
            if case.numerics.pair_loop == "symmetric"
            else "gather: every particle over all its neighbours, each pair twice")
    lines.append(f"  force loop: {loop} (numerics.pair_loop)")
    if sim is not None:
        lines.append(f"  pair loop: {sim.combination}")
        lines.append(f"  stages: {', '.join(sim.stages)}")
    n = scene.n_fluid + scene.n_wall
    serial_below = int(scene.params.get("min_parallel_particles",
                                        _core.Config().min_parallel_particles))
    if n < serial_below:
        lines.append(f"  threads: 1 (fewer than {serial_below} particles run serially; "
                     "min_parallel_particles)")
    else:
        adapt = ("fewer while that is measured to be faster" if case.run.adaptive_threads
                 else "fixed")
        lines.append(f"  threads: {_core.max_threads()} ({adapt}; run.threads, "
                     f"run.adaptive_threads); waits: {wait_policy()}")
    for w in case_mod.warnings_for(case):
        lines.append(f"  warning: {w}")
    return lines


def run_folder(case: Case, out_dir: str | Path | None = None) -> Path:
    """The output folder of a run: ``out_dir``, else output.folder, else runs/<case name>."""
    return Path(out_dir or case.output.folder or Path("runs") / _safe(case.name))


class _Probes:
    """The per-sample measurements of a flume run and the profile accumulator."""

    def __init__(self, case: Case, scene: Scene) -> None:
        H = case.flow.H
        self.x_window = x_window(case)
        self.gauge_x = gauge_positions(case)
        self.h = scene.params["h"]
        self.dp = case.numerics.dp
        self.rho0 = scene.meta["rho0"]
        self.period = scene.meta["length"] if case.flume.mode == "periodic" else None
        # Bins one lattice row high (dy = H/round(H/dp), about dp), aligned with the rows, so
        # that every bin holds one layer of particles and the profile does not alias.
        dy = scene.meta["derived"].dy
        edges = np.arange(0.0, H + 0.5 * dy, dy)
        self.acc = probes.ProfileAccumulator(edges, x_window=self.x_window)
        # Profiles at stations along the flume (run.stations_H), sampled with the main one.
        self.stations = [(x_H, probes.ProfileAccumulator(edges, x_window=w))
                         for x_H, w in station_windows(case)]

    def station_states(self) -> dict[str, dict[str, Any]]:
        return {f"station_{k}": acc.state() for k, (_, acc) in enumerate(self.stations)}

    def load_station_states(self, ckpt: dict[str, Any], time_s: float, spinup: float) -> None:
        for k, (x_H, acc) in enumerate(self.stations):
            if f"station_{k}" in ckpt:
                acc.load_state(ckpt[f"station_{k}"])
            elif time_s > spinup:
                raise ValueError(f"the checkpoint holds no profile for the station at {x_H:g} H "
                                 f"and its averaging started at {spinup:g} s")

    def sample(self, sim: Simulation) -> Sample:
        snap = probes.snapshot(sim)
        pos = snap["position"]
        # The volume gauge over a strip a whole number of dp columns wide (probes.py).
        elev = probes.free_surface_elevation(pos, snap["mass"], self.gauge_x, self.h, self.rho0,
                                             period=self.period, density=snap["density"],
                                             width=self.dp * round(4 * self.h / self.dp))
        sel = (pos[:, 0] >= self.x_window[0]) & (pos[:, 0] < self.x_window[1])
        umean = float(np.mean(snap["velocity"][sel, 0])) if sel.any() else math.nan
        nodes = sim.wall_function_nodes()
        def node(key: str) -> np.ndarray | None:
            return None if nodes is None or key not in nodes else nodes[key].copy()

        return Sample(sim.time, snap, sel, self.gauge_x, elev, umean, node("friction_velocity"),
                      node("stress"), node("ghost_velocity"))

    def accumulate(self, sim: Simulation, sample: Sample) -> None:
        snap = sample.snapshot
        self.acc.add(snap["position"], snap["velocity"], snap.get("tau_sps_xy"), sample.time)
        self.acc.add_flux(sim.shear_stress_flux(self.acc.y_edges, self.x_window))
        for _, acc in self.stations:
            acc.add(snap["position"], snap["velocity"], snap.get("tau_sps_xy"), sample.time)


def run_case(case: Case | None, out_dir: str | Path | None = None, *,
             quiet: bool = False, write: bool = True, resume: bool = False,
             hooks: Sequence[SampleHook] = (), max_steps: int | None = None,
             threads: int | None = None, overwrite: bool = False) -> RunResult:
    """Run a resolved case; returns the averaged profiles and their errors.

    With ``resume`` the run continues from the newest complete checkpoint in ``out_dir``
    (the case stored there wins and ``case`` may be None, except for ``threads``: given, it
    replaces run.threads, so that a run can continue on more cores; the physics is the
    same, the last bits of the result are not). ``hooks`` see the simulation at every
    sample (controllers of u_g and U_buf are hooks); their states are checkpointed, pass
    the hooks again to continue them on resume. ``max_steps`` stops after that many steps
    as if interrupted (tests). Raises RunFailed when a diagnostic check fails and
    RunInterrupted on SIGINT/SIGTERM, in both cases after writing what is needed to inspect
    or resume.

    The folder is locked for the run (a second run into it is refused). A new run into a
    folder that holds another run is refused unless ``overwrite``, which clears it; a resume
    verifies the checkpoints' checksums (a damaged one is skipped for the one before) and
    refuses a checkpoint of another case or a missing or cut run.h5.
    """
    stop = _StopFlag()
    with stop.installed():
        folder: Path | None = None
        if resume:
            if out_dir is None and case is None:
                raise ValueError("resume needs the run folder")
            folder = Path(out_dir) if out_dir is not None else run_folder(case)  # type: ignore[arg-type]
        elif case is None:
            raise ValueError("run_case needs a case (or resume=True)")
        elif write:
            folder = run_folder(case, out_dir)
        lock = _FolderLock(folder, create=not resume) if folder is not None else None
        try:
            ckpt = None
            if resume:
                assert folder is not None
                ckpt, case = _resume_point(folder, case, check_run_file=write, quiet=quiet)
            elif folder is not None:
                _clear_or_refuse(folder, overwrite)
            assert case is not None
            return _run(case, folder, ckpt, quiet=quiet, write=write, hooks=hooks,
                        max_steps=max_steps, threads=threads, stop=stop)
        finally:
            if lock is not None:
                lock.release()


def _clear_or_refuse(folder: Path, overwrite: bool) -> None:
    """A new run into ``folder``: refuse one that holds another run, unless ``overwrite``."""
    held = [p for p in (folder / "run.h5", folder / "checkpoints") if p.exists()]
    if not held:
        return
    if not overwrite:
        raise ValueError(
            f"output folder {str(folder)!r} holds another run ({', '.join(p.name for p in held)}); "
            "give --overwrite to replace it, --resume to continue it, or another --out")
    for p in (folder / "run.h5", folder / "run.xdmf"):
        p.unlink(missing_ok=True)
    shutil.rmtree(folder / "checkpoints", ignore_errors=True)


def _resume_point(folder: Path, case: Case | None, *, check_run_file: bool,
                  quiet: bool) -> tuple[dict[str, Any], Case]:
    """The newest intact checkpoint of ``folder`` and its case; damaged ones are skipped
    with a message, one of another case or a run.h5 that cannot be continued is refused."""
    where = str(folder / "checkpoints")
    cps = list_checkpoints(folder)
    listed = {p.name for p in cps}
    for p in sorted((folder / "checkpoints").glob("ckpt-*.h5")):
        if p.name not in listed:
            print(f"sphflume: warning: checkpoint {str(p)!r} is incomplete or unreadable; "
                  "skipped", file=sys.stderr, flush=True)
    if not cps:
        raise ValueError(f"no complete checkpoint in {where!r} to resume from")
    ckpt = None
    for p in reversed(cps):
        try:
            ckpt = read_checkpoint(p)
            stored = case_mod.loads(ckpt["case_toml"], str(p))
            missing = {"state", "accumulator", "loop"} - set(ckpt)
            if missing:
                raise CheckpointError(f"checkpoint {str(p)!r} lacks {', '.join(sorted(missing))}")
            # Its case text is covered by the checksum read_checkpoint verified. The hash it
            # carries is not compared here: written by an earlier version, it hashes that
            # version's key set, and a key added since (read as its default) would reject
            # every checkpoint of a run in progress. Cases are compared under this version's
            # schema below.
            break
        except (CheckpointError, case_mod.CaseError) as err:
            print(f"sphflume: warning: {err}; trying the one before", file=sys.stderr, flush=True)
            ckpt = None
    if ckpt is None:
        raise ValueError(f"no intact checkpoint in {where!r} to resume from")
    if case is not None and case_hash(case) != case_hash(stored):
        raise ValueError(f"the checkpoint in {where!r} holds another case ({stored.name!r}); "
                         "resume it without a case, or start the new one in another folder")
    if check_run_file:
        _check_run_file(folder / "run.h5", stored, len(ckpt["loop"]["sample_times"]))
    return ckpt, stored


def _check_run_file(path: Path, case: Case, samples: int) -> None:
    """A resume appends to run.h5: it must exist, be readable, hold this case and at least
    the samples of the checkpoint."""
    import h5py

    fix = ("; the checkpoint cannot restore what it held (frames and probe series): start the "
           "run again with --overwrite")
    if not path.exists():
        raise ValueError(f"{str(path)!r} is missing" + fix)
    try:
        with h5py.File(path, "r") as f:
            text = f.attrs.get("case_toml", "")
            rows = f["probes/time"].shape[0] if "probes/time" in f else 0
    except (OSError, KeyError) as err:
        raise ValueError(f"{str(path)!r} is unreadable ({err})" + fix) from None
    # The file's case read under this version's schema (its stored hash is of the key set of
    # the version that wrote it).
    text = text.decode() if isinstance(text, bytes) else str(text)
    try:
        stored = case_mod.loads(text) if text else None
    except case_mod.CaseError:
        stored = None
    if text and (stored is None or case_hash(stored) != case_hash(case)):
        raise ValueError(f"{str(path)!r} holds another case than its checkpoints" + fix)
    if rows < samples:
        raise ValueError(f"{str(path)!r} is cut: {rows} probe samples where the checkpoint "
                         f"has {samples}" + fix)


def _run(case: Case, folder: Path | None, ckpt: dict[str, Any] | None, *, quiet: bool,
         write: bool, hooks: Sequence[SampleHook], max_steps: int | None,
         threads: int | None, stop: _StopFlag) -> RunResult:
    if threads is not None:
        if threads < 0:
            raise ValueError(f"threads = {threads}: must be >= 0 (0 = all cores)")
        case = case.replace(run={"threads": int(threads)})
    case_toml = case_mod.dumps(case)
    scene = scene_from_case(case)
    # The case's own hook (flume.level_window), checkpointed and resumed with the run's.
    discharge = DischargeHook(case, scene) if case.flume.buffer_control == "discharge" else None
    level = (LevelHook(case, on_top_up=discharge.rescale if discharge is not None else None)
             if case.flume.level_window else None)
    hooks = [*hooks, *(hk for hk in (discharge, level) if hk is not None)]
    set_threads(case.run.threads)
    sim = Simulation.from_scene(scene)
    sim.adaptive_threads = case.run.adaptive_threads
    prb = _Probes(case, scene)
    loop = _Loop()
    if ckpt is not None:
        sim.set_state(ckpt["state"])
        prb.acc.load_state(ckpt["accumulator"])
        prb.load_station_states(ckpt, sim.time, case.run.spinup)
        loop = _Loop.from_state(ckpt["loop"])
        for hook in hooks:
            if hook.name in ckpt:
                hook.load_state(ckpt[hook.name])
    if not quiet:
        print("\n".join(describe(case, scene, sim)), flush=True)
        if ckpt is not None:
            print(f"resuming at t = {sim.time:.4f} s, step {sim.step_count}", flush=True)
            continued = {h.name for h in hooks}
            for name in ("controller", "buffer_controller"):
                if name in ckpt and name not in continued:
                    print(f"warning: the checkpoint holds a {name.replace('_', ' ')} state that "
                          "this resume does not continue; its value stays as it was at the "
                          "checkpoint", flush=True)
    digest = case_hash(case)
    writer = (_open_writer(folder, case_toml, sim, loop, resumed=ckpt is not None, digest=digest)
              if write else None)
    loop.segment_start = time.perf_counter()
    try:
        _loop(case, sim, scene, prb, loop, hooks, writer, folder, case_toml, stop, max_steps,
              quiet, digest)
        result = _results(case, sim, prb, loop, loop.wall_seconds(),
                          writer.path if writer is not None else None)
        if level is not None:
            result.extra["level"] = level.results()
            result.extra["level_lines"] = level.lines()
        if discharge is not None:
            result.extra["level"] = {**result.extra.get("level", {}), **discharge.results()}
            result.extra["level_lines"] = [*result.extra.get("level_lines", []),
                                           *discharge.lines(sim)]
        if writer is not None:
            _write_results(writer, case, sim, result)
    finally:
        if writer is not None:
            writer.close()
    if not quiet:
        print("\n".join(summary_lines(result)), flush=True)
    if stop.signal is not None:  # it came during the last chunk of steps: the run is complete
        if writer is not None and folder is not None:
            _checkpoint(folder, case_toml, sim, prb, loop, hooks, digest)
        raise RunInterrupted(f"stopped by signal {stop.signal} at the end time t = {sim.time:.6g} s, "
                             f"step {sim.step_count}; the run is complete and its results are "
                             "written" + (f" to {writer.path}" if writer is not None else ""))
    undefined = _undefined(result)
    if undefined:
        raise RunFailed("the run's results are undefined: " + "; ".join(undefined)
                        + (f" (written to {writer.path})" if writer is not None else ""))
    return result


def _undefined(res: RunResult) -> list[str]:
    """What of a run's results is not a finite number, and why that can be."""
    out = []
    e = res.errors
    if not (math.isfinite(e["main"]) and math.isfinite(e["surface"])):
        out.append("the profile error of the main and near-surface zones is not finite (no "
                   "sample in the averaging window, or no particle in the x-window)")
    if not math.isfinite(res.depth_mean_u):
        out.append("the depth-mean velocity is not finite (no sample after run.spinup in the "
                   "x-window)")
    if not np.isfinite(np.asarray(res.gauges_mean, dtype=float)).all():
        out.append("a gauge saw no water")
    return out


def _open_writer(folder: Path | None, case_toml: str, sim: Simulation, loop: _Loop, *,
                 resumed: bool, digest: str) -> RunWriter:
    assert folder is not None
    path = folder / "run.h5"
    params = config_dict(sim.config)
    if resumed and path.exists():
        writer = RunWriter(path, case_toml=case_toml, params=params, version=__version__,
                           mode="a", case_hash=digest)
        writer.truncate(len(loop.sample_times), sim.time)
        return writer
    return RunWriter(path, case_toml=case_toml, params=params, version=__version__,
                     case_hash=digest)


def _checkpoint(folder: Path, case_toml: str, sim: Simulation, prb: _Probes, loop: _Loop,
                hooks: Sequence[SampleHook], digest: str) -> Path:
    groups: dict[str, dict[str, Any] | None] = {
        "state": sim.get_state(), "accumulator": prb.acc.state(), "loop": loop.state(),
        **prb.station_states()}
    groups.update({hook.name: hook.state() for hook in hooks})
    return write_checkpoint(folder, step=sim.step_count, time_s=sim.time, case_toml=case_toml,
                            version=__version__, groups=groups, case_hash=digest)


def _loop(case: Case, sim: Simulation, scene: Scene, prb: _Probes,
          loop: _Loop, hooks: Sequence[SampleHook], writer: RunWriter | None,
          folder: Path | None, case_toml: str, stop: _StopFlag, max_steps: int | None,
          quiet: bool, digest: str) -> None:
    """Advance to the end time; between chunks of steps: frames, samples and their hooks,
    checkpoints, the diagnostic checks and a stop on a signal."""
    r = case.run
    H, dp = case.flow.H, case.numerics.dp
    h = scene.params["h"]
    limits = diagnostics.Limits(
        rho0=scene.meta["rho0"], density_band=r.density_band, bed_y=0.0,
        bed_tolerance=0.5 * dp, x_range=(-2 * h, scene.meta["length"] + 2 * h), y_max=3 * H,
        dt_collapse=r.dt_collapse, u_max=scene.params["c0"] / 3)
    checkpoints = writer is not None and folder is not None
    progress = _Progress(r.end_time, quiet, sim.time, sim.step_count)
    last_ckpt_wall = time.perf_counter()
    steps_at_start = sim.step_count
    loop.segment_first_step = steps_at_start
    try:
        while True:
            if sim.time >= loop.next_frame - 1e-12:
                if writer is not None and case.output.frames:
                    writer.write_frame(sim.time, sim.step_count, _frame(sim))
                loop.next_frame += r.output_interval
            if sim.time >= loop.next_sample - 1e-12:
                sample = prb.sample(sim)
                loop.gauge_rows.append(sample.gauges)
                loop.umean_series.append(sample.depth_mean_u)
                loop.sample_times.append(sample.time)
                if sample.bed_friction_velocity is not None:
                    loop.bed_rows.append(sample.bed_friction_velocity)
                for hook in hooks:
                    hook.on_sample(sim, sample)
                if sim.time >= r.spinup:
                    prb.accumulate(sim, sample)
                if writer is not None:
                    row = {"gauges": sample.gauges, "depth_mean_u": sample.depth_mean_u}
                    for key in ("bed_friction_velocity", "bed_stress", "bed_ghost_velocity"):
                        value = getattr(sample, key)
                        if value is not None:
                            row[key] = value
                    writer.append_probes(sim.time, row)
                loop.next_sample += r.sample_interval
            if checkpoints and (sim.time >= loop.next_checkpoint - 1e-12
                                or time.perf_counter() - last_ckpt_wall >= r.checkpoint_wall_seconds):
                if sim.time >= loop.next_checkpoint - 1e-12:
                    loop.next_checkpoint += r.checkpoint_interval
                _checkpoint(folder, case_toml, sim, prb, loop, hooks, digest)  # type: ignore[arg-type]
                last_ckpt_wall = time.perf_counter()
            if sim.time >= r.end_time - 1e-12:
                return
            if stop.signal is not None or (
                max_steps is not None and sim.step_count - steps_at_start >= max_steps
            ):
                if checkpoints:
                    _checkpoint(folder, case_toml, sim, prb, loop, hooks, digest)  # type: ignore[arg-type]
                raise RunInterrupted(
                    f"stopped at t = {sim.time:.6g} s, step {sim.step_count}"
                    + (f" by signal {stop.signal}" if stop.signal is not None else "")
                    + "; a checkpoint was written, continue with `sphflume run --resume "
                    + f"{folder}`")
            target = min(loop.next_sample, loop.next_frame, r.end_time)
            chunk = r.check_every
            if max_steps is not None:
                chunk = min(chunk, max_steps - (sim.step_count - steps_at_start))
            if target <= sim.time:  # every event time lies ahead once handled above
                raise RuntimeError(f"internal: no progress at t = {sim.time} (target {target})")
            try:
                sim.advance(target, max_steps=chunk)
            except RuntimeError as err:  # the engine refuses a diverged state
                # Name what diverged and where from the state the engine stopped in.
                state = diagnostics.check(sim, limits)
                detail = f"; {state.detail()}" if state is not None else ""
                if writer is not None:
                    writer.write_frame(sim.time, sim.step_count, _frame(sim))
                raise RunFailed(f"run stopped at step {sim.step_count}, t = {sim.time:.6g} s: "
                                f"{err}{detail}"
                                + (f"; last frame written to {writer.path}" if writer is not None else "")) from None
            failure = diagnostics.check(sim, limits)
            if failure is not None:
                if writer is not None:
                    writer.write_frame(sim.time, sim.step_count, _frame(sim))
                raise RunFailed(failure.message()
                                + (f"; last frame written to {writer.path}" if writer is not None else ""))
            progress.update(sim.time, sim.step_count)
    finally:
        progress.close()


def _results(case: Case, sim: Simulation, prb: _Probes, loop: _Loop,
             wall: float, path: Path | None) -> RunResult:
    f, r = case.flow, case.run
    H, s, ks = f.H, f.s, f.ks
    prof = prb.acc.profiles(nu=f.nu)
    offset = case.turbulence.offset
    y = prof["y"]
    prof["u_theory"] = theory.log_law(np.maximum(y, 1e-9), H, s, ks, g=f.g, nu=f.nu)
    prof["tau_theory"] = theory.total_shear_stress(y, H, s, g=f.g)
    prof["mixing_length_theory"] = theory.mixing_length(
        y + (theory.OFFSET_FRACTION * ks if offset else 0.0), H, case.turbulence.coles_pi)
    errors = probes.profile_errors(y, prof["u"], H, s, ks, g=f.g, nu=f.nu)
    times = np.asarray(loop.sample_times)
    spin = times >= r.spinup
    gauges = np.asarray(loop.gauge_rows, dtype=float).reshape(len(times), -1)
    gmean = np.nanmean(gauges[spin], axis=0) if spin.any() else np.nanmean(gauges, axis=0)
    useries = np.asarray(loop.umean_series)
    u_avg = float(np.nanmean(useries[spin])) if spin.any() else math.nan
    # Convergence of the running mean over the averaging window (paper Fig. 6b): relative
    # standard deviation of the running mean over its last 1.75 s (or the whole window).
    rsd = math.nan
    if spin.sum() >= 3:
        w = max(2, min(int(spin.sum()), int(round(1.75 / r.sample_interval))))
        rsd = float(probes.running_mean_rsd(useries[spin], w)[-1])
    extra: dict[str, Any] = {"running_mean_rsd": rsd, "sim": sim,
                             "thread_use": sim.thread_use(),
                             "list_builds": (sim.list_builds,
                                             sim.step_count - loop.segment_first_step)}
    if prb.stations:
        # Per station (centre in H): y, u, the log law and the MRE by zone.
        st: dict[float, dict[str, Any]] = {}
        for x_H, acc in prb.stations:
            sp = acc.profiles(nu=f.nu)
            sp["u_theory"] = prof["u_theory"]
            st[x_H] = {**{k: sp[k] for k in ("y", "u", "u_theory", "count")},
                       "errors": probes.profile_errors(sp["y"], sp["u"], H, s, ks, g=f.g,
                                                       nu=f.nu)}
        extra["stations"] = st
    if loop.bed_rows:
        # The wall function's u_tau, mean over its nodes and the averaging window.
        bed = np.asarray(loop.bed_rows, dtype=float).reshape(len(loop.bed_rows), -1)
        keep = spin[-len(bed):] if spin.any() else np.ones(len(bed), dtype=bool)
        u_tau = float(np.mean(bed[keep]))
        extra["bed_friction_velocity"] = u_tau
        extra["bed_stress"] = float(f.rho0 * np.mean(bed[keep] * np.abs(bed[keep])))
    return RunResult(case, prof, errors, gmean, prb.gauge_x, u_avg, wall, sim.step_count,
                     sim.size, int(sim.is_fluid.sum()), path, extra=extra)


def _write_results(writer: RunWriter, case: Case, sim: Simulation,
                   res: RunResult) -> None:
    f = case.flow
    e = res.errors
    writer.write_arrays("profiles", res.profiles)
    for x_H, sp in res.extra.get("stations", {}).items():
        e_st = sp["errors"]
        writer.write_arrays(f"stations/{x_H:g}H", {k: sp[k] for k in ("y", "u", "u_theory", "count")})
        writer.set_attrs(f"stations/{x_H:g}H", {"x_H": x_H, "mre_inner": e_st["inner"],
                                                 "mre_main": e_st["main"],
                                                 "mre_surface": e_st["surface"]})
    writer.set_attrs("results", {
        "mre_inner": e["inner"], "mre_main": e["main"], "mre_surface": e["surface"],
        "depth_mean_u": res.depth_mean_u,
        "depth_mean_u_theory": theory.depth_mean_velocity(f.H, f.s, f.ks, g=f.g, nu=f.nu),
        "gauge_x": np.asarray(res.gauge_x), "gauge_depth": res.gauges_mean,
        "wall_seconds": res.wall_seconds, "steps": sim.step_count, "particles": sim.size,
        "end_time": sim.time,
        "ghost_velocity": float(sim.field("wall_velocity")[~sim.is_fluid, 0].mean()),
        "running_mean_rsd": res.extra["running_mean_rsd"],
        "bed": case.flume.bed,
        **({"buffer_velocity": sim.buffer_velocity} if sim.buffer_velocity is not None else {}),
        **{k: res.extra[k] for k in ("bed_friction_velocity", "bed_stress") if k in res.extra},
        **res.extra.get("level", {}),
    })


def summary_lines(res: RunResult) -> list[str]:
    f = res.case.flow
    H = f.H
    e = res.errors
    lines = [
        f"done: {res.steps} steps, {res.particles} particles, wall time {res.wall_seconds:.1f} s",
        f"profile MRE against the log law: inner {e['inner'] * 100:.2f} %, "
        f"main {e['main'] * 100:.2f} %, near-surface {e['surface'] * 100:.2f} %",
        f"depth-mean velocity {res.depth_mean_u:.4f} m/s "
        f"(log law {theory.depth_mean_velocity(H, f.s, f.ks, g=f.g, nu=f.nu):.4f})",
        "gauge depths: " + ", ".join(
            f"x = {x / H:.1f} H: {d * 1e3:.2f} mm ({(d / H - 1) * 100:+.2f} %)"
            for x, d in zip(res.gauge_x, res.gauges_mean)),
    ]
    use = res.extra.get("thread_use")
    if use and sum(use["steps_at"]) > 0:
        at = use["steps_at"]
        lines.append("threads (run.adaptive_threads; this segment of the run): steps at "
                     + ", ".join(f"{t}: {n}" for t, n in enumerate(at) if t > 0 and n > 0)
                     + f"; {use['probes']} probes, {use['switches']} switches")
    builds = res.extra.get("list_builds")
    if builds and builds[1] > 0:
        lines.append(f"neighbour list (this segment of the run): sorted and built {builds[0]} "
                     f"times in {builds[1]} steps, kept in between (Config.list_reuse)")
    if "bed_friction_velocity" in res.extra:
        u_star = theory.friction_velocity(H, f.s, g=f.g)
        u_tau = res.extra["bed_friction_velocity"]
        tau_b = res.extra["bed_stress"]
        lines.append(f"wall function: mean u_tau = {u_tau:.5f} m/s (u* = {u_star:.5f}, "
                     f"{(u_tau / u_star - 1) * 100:+.2f} %), bed stress {tau_b:.4f} Pa "
                     f"(rho g H s = {f.rho0 * u_star ** 2:.4f}, "
                     f"{(tau_b / (f.rho0 * u_star ** 2) - 1) * 100:+.2f} %)")
    lines += res.extra.get("level_lines", [])
    if res.path is not None:
        lines.append(f"output: {res.path}")
    return lines


def _frame(sim: Simulation) -> dict[str, np.ndarray]:
    return {k: sim.field(k).copy() for k in FRAME_FIELDS}


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.()" else "_" for c in name)
