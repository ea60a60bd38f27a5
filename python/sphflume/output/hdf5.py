"""The HDF5 files of a run: ``run.h5``, its checkpoints and its calibration results.

Layout of ``run.h5``::

    /                      attrs: sphflume_version, case_toml, params_json, created
    /frames/NNNNNN/<field>  particle fields of frame N, attrs: time, step
    /probes/time            probe sample times [s]
    /probes/<name>          one row per sample (e.g. gauges, depth_mean_u)
    /profiles/<name>        averaged vertical profiles and their theory
    /results                attrs: scalar results (errors by zone, depth, ...)
    /calibration, /calibration_buffer_velocity   attrs: a calibration's result

A checkpoint (``checkpoints/ckpt-<step>.h5``) holds one group per part of the run (the
engine state, the profile accumulator, the run loop, each hook): arrays as datasets,
scalars as attributes; the root attributes hold the case, the time, the step and
``complete = 1``, written last (a file cut by a crash is skipped).

The file is flushed after every frame and probe block, and the XDMF sidecar is rewritten
after every frame, so both stay readable if the run dies.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from sphflume.output.xdmf import write_xdmf

# Mass is written because flume.level_window scales it during a run (a frame's volumes
# m / rho then need no factor from elsewhere).
FRAME_FIELDS = ("position", "velocity", "density", "pressure", "mass", "kind", "id")


class OutputError(OSError):
    """Writing a run's files failed (a full disk, a file-size limit, ...); the message names
    the file. ``broken``: the failure happened inside HDF5, which may leave the library in a
    state where closing the file at exit crashes (the CLI then exits at once)."""

    def __init__(self, message: str, broken: bool = False) -> None:
        super().__init__(message)
        self.broken = broken


#: Room kept free for HDF5's own structures (object headers, B-trees, a new chunk) on top of
#: the data of each write.
WRITE_MARGIN = 16 * 1024


def ensure_room(path: Path, nbytes: int) -> None:
    """Refuse a write of ``nbytes`` into ``path`` that would pass the file-size limit
    (``ulimit -f``) or the free disk space, before HDF5 starts it: a write that fails inside
    HDF5 leaves the file's structures half written, one refused here leaves the file whole."""
    import resource
    import shutil

    need = int(nbytes) + WRITE_MARGIN
    size = path.stat().st_size if path.exists() else 0
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and size + need > soft:
        raise OutputError(f"writing to {str(path)!r} would pass the file-size limit of {soft} "
                          f"bytes (ulimit -f): the file holds {size} bytes and the next write "
                          f"needs up to {need}")
    free = shutil.disk_usage(path.parent).free
    if need > free:
        raise OutputError(f"writing to {str(path)!r} needs up to {need} bytes and the disk has "
                          f"{free} free")


class CheckpointError(ValueError):
    """A checkpoint that cannot be trusted: unreadable, incomplete or failing its checksum."""


def _guarded(what: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Turn any failure of a RunWriter method into one OutputError naming the file."""

    def wrap(method: Callable[..., Any]) -> Callable[..., Any]:
        def inner(self: RunWriter, *args: Any, **kwargs: Any) -> Any:
            try:
                return method(self, *args, **kwargs)
            except OutputError:
                raise
            except (OSError, RuntimeError, ValueError, KeyError) as err:
                raise OutputError(f"writing {what} to {str(self.path)!r} failed: {err}",
                                  broken=True) from None

        inner.__doc__ = method.__doc__
        return inner

    return wrap


class RunWriter:
    def __init__(self, path: str | Path, *, case_toml: str, params: dict[str, Any],
                 version: str, mode: str = "w", case_hash: str = "") -> None:
        self.path = Path(path)
        self.xdmf_path = self.path.with_suffix(".xdmf")
        self._open(case_toml, params, version, mode, case_hash)

    @_guarded("the run file")
    def _open(self, case_toml: str, params: dict[str, Any], version: str, mode: str,
              case_hash: str) -> None:
        ensure_room(self.path, len(case_toml) + 8 * len(params) * 32)
        self.file = h5py.File(self.path, mode)
        if mode == "w":
            self.file.attrs["sphflume_version"] = version
            self.file.attrs["case_toml"] = case_toml
            self.file.attrs["case_hash"] = case_hash
            self.file.attrs["params_json"] = json.dumps(params, default=str)
            self.file.attrs["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.frames: list[tuple[str, float, int, list[tuple[str, int]]]] = []
        if "frames" in self.file:
            for name in sorted(self.file["frames"]):
                g = self.file["frames"][name]
                n = g["position"].shape[0]
                fl = [(k, g[k].shape[1] if g[k].ndim == 2 else 1) for k in g]
                self.frames.append((g.name, float(g.attrs["time"]), n, fl))
        self.file.flush()

    @_guarded("a particle frame")
    def write_frame(self, time_s: float, step: int, fields: dict[str, np.ndarray]) -> None:
        ensure_room(self.path, sum(a.nbytes for a in fields.values()))
        frames = self.file.require_group("frames")
        name = f"{len(frames):06d}"
        name = f"{int(name) if name not in frames else len(frames):06d}"
        while name in frames:
            name = f"{int(name) + 1:06d}"
        g = frames.create_group(name)
        g.attrs["time"] = time_s
        g.attrs["step"] = step
        info = []
        for key, arr in fields.items():
            g.create_dataset(key, data=arr, compression="gzip", compression_opts=1)
            info.append((key, arr.shape[1] if arr.ndim == 2 else 1))
        self.file.flush()
        self.frames.append((g.name, time_s, len(fields["position"]), info))
        write_xdmf(self.xdmf_path, self.path.name, self.frames)

    @_guarded("the probe series")
    def append_probes(self, time_s: float, values: dict[str, np.ndarray | float]) -> None:
        ensure_room(self.path, 0)
        g = self.file.require_group("probes")
        for key, val in {"time": time_s, **values}.items():
            row = np.atleast_1d(np.asarray(val, dtype=float))
            if key not in g:
                g.create_dataset(key, shape=(0, *row.shape), maxshape=(None, *row.shape),
                                 dtype="f8", chunks=(256, *row.shape))
            ds = g[key]
            ds.resize(ds.shape[0] + 1, axis=0)
            ds[-1] = row
        self.file.flush()

    @_guarded("the results")
    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None:
        ensure_room(self.path, sum(np.asarray(v).nbytes for v in attrs.values()))
        g = self.file.require_group(group)
        for k, v in attrs.items():
            g.attrs[k] = v
        self.file.flush()

    @_guarded("the profiles")
    def write_arrays(self, group: str, arrays: dict[str, np.ndarray]) -> None:
        ensure_room(self.path, sum(np.asarray(v).nbytes for v in arrays.values()))
        g = self.file.require_group(group)
        for k, v in arrays.items():
            if k in g:
                del g[k]
            g.create_dataset(k, data=np.asarray(v))
        self.file.flush()

    @_guarded("the run file (resume)")
    def truncate(self, samples: int, time_s: float) -> None:
        """Drop probe rows beyond the first ``samples`` and frames after ``time_s`` (resume)."""
        if "probes" in self.file:
            for ds in self.file["probes"].values():
                if ds.shape[0] > samples:
                    ds.resize(samples, axis=0)
        if "frames" in self.file:
            for name in sorted(self.file["frames"]):
                if float(self.file["frames"][name].attrs["time"]) > time_s + 1e-12:
                    del self.file["frames"][name]
        self.frames = [f for f in self.frames if f[1] <= time_s + 1e-12]
        for k in ("profiles", "results"):
            if k in self.file:
                del self.file[k]
        self.file.flush()
        write_xdmf(self.xdmf_path, self.path.name, self.frames)

    def close(self) -> None:
        try:
            if self.file.id.valid:
                self.file.close()
        except (OSError, RuntimeError):
            pass  # the failure that made us close was reported already


def read_run(path: str | Path) -> dict[str, Any]:
    """Everything but the particle frames, as plain numpy arrays and dicts."""
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        out["attrs"] = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        out["params"] = json.loads(out["attrs"].get("params_json", "{}"))
        for group in ("probes", "profiles"):
            out[group] = {k: f[group][k][()] for k in f[group]} if group in f else {}
        out["results"] = dict(f["results"].attrs) if "results" in f else {}
        out["calibration"] = dict(f["calibration"].attrs) if "calibration" in f else {}
        out["frame_times"] = [float(f["frames"][k].attrs["time"]) for k in sorted(f["frames"])] if "frames" in f else []
    return out


# -- calibration results ------------------------------------------------------------------


def write_attrs(path: str | Path, group: str, attrs: Mapping[str, Any]) -> None:
    """Write ``attrs`` into ``group`` of an existing file (a calibration into its run.h5);
    a value HDF5 cannot hold is written as its text."""
    with h5py.File(path, "a") as f:
        g = f.require_group(group)
        for k, v in attrs.items():
            try:
                g.attrs[k] = v
            except TypeError:
                g.attrs[k] = str(v)


# -- checkpoints ----------------------------------------------------------------------------

#: Checkpoints kept per run folder (the newest ones).
CHECKPOINT_KEEP = 2


def checkpoint_dir(folder: str | Path) -> Path:
    return Path(folder) / "checkpoints"


def list_checkpoints(folder: str | Path) -> list[Path]:
    """Complete checkpoints of a run folder, oldest first."""
    out = []
    for p in sorted(checkpoint_dir(folder).glob("ckpt-*.h5")):
        try:
            with h5py.File(p, "r") as f:
                if f.attrs.get("complete", 0) == 1:
                    out.append(p)
        except Exception:  # a file cut by a crash or damaged: skipped
            continue
    return out


def checksum(case_toml: str, groups: Mapping[str, Mapping[str, Any] | None]) -> str:
    """SHA-256 over the case text and every value of every group (dtype, shape and bytes),
    in sorted order: what a checkpoint holds, as read back or as written."""
    h = hashlib.sha256(case_toml.encode())
    for name in sorted(g for g in groups if groups[g] is not None):
        values = groups[name]
        assert values is not None
        for key in sorted(values):
            a = np.ascontiguousarray(np.asarray(values[key]))
            h.update(f"/{name}/{key}:{a.dtype.str}:{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def write_checkpoint(folder: str | Path, *, step: int, time_s: float, case_toml: str,
                     version: str, groups: Mapping[str, Mapping[str, Any] | None],
                     keep: int = CHECKPOINT_KEEP, case_hash: str = "") -> Path:
    """Write a checkpoint atomically (a temporary file renamed) and prune all but the newest
    ``keep``. ``groups``: name -> {key: value}; arrays (and lists) become datasets, scalars
    attributes; a None group is left out. The file carries the checksum of its content
    (:func:`checksum`) and the case's hash. A failure raises OutputError."""
    d = checkpoint_dir(folder)
    final = d / f"ckpt-{step:010d}.h5"
    tmp = d / (final.name + ".tmp")
    d.mkdir(parents=True, exist_ok=True)
    ensure_room(tmp, len(case_toml) + sum(
        np.asarray(v).nbytes for values in groups.values() if values for v in values.values()))
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["case_toml"] = case_toml
            f.attrs["sphflume_version"] = version
            f.attrs["case_hash"] = case_hash
            for name, values in groups.items():
                if values is None:
                    continue
                g = f.create_group(name)
                for k, v in values.items():
                    if isinstance(v, (np.ndarray, list, tuple)):
                        g.create_dataset(k, data=np.asarray(v))
                    else:
                        g.attrs[k] = v
            f.attrs["time"] = time_s
            f.attrs["step"] = step
            f.attrs["checksum"] = checksum(case_toml, groups)
            f.attrs["complete"] = 1
        os.replace(tmp, final)
    except (OSError, RuntimeError, ValueError) as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"writing the checkpoint {str(final)!r} failed: {err}",
                          broken=True) from None
    for old in list_checkpoints(folder)[:-keep]:
        old.unlink(missing_ok=True)
    return final


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint as {"case_toml", "case_hash", "time", "step", <group>: {key: value}},
    verified against its checksum (CheckpointError when it cannot be trusted)."""
    out: dict[str, Any] = {}
    groups: dict[str, dict[str, Any]] = {}
    try:
        with h5py.File(path, "r") as f:
            for name, g in f.items():
                values: dict[str, Any] = {k: g[k][()] for k in g}
                values.update({k: g.attrs[k] for k in g.attrs})
                groups[name] = values
            text = f.attrs["case_toml"]
            out["case_toml"] = text.decode() if isinstance(text, bytes) else str(text)
            out["case_hash"] = str(f.attrs.get("case_hash", ""))
            out["time"] = float(f.attrs["time"])
            out["step"] = int(f.attrs["step"])
            stored = str(f.attrs.get("checksum", ""))
    except Exception as err:  # whatever HDF5 makes of damaged bytes
        raise CheckpointError(f"checkpoint {str(path)!r} is unreadable "
                              f"({type(err).__name__}: {err})") from None
    if not stored:
        raise CheckpointError(f"checkpoint {str(path)!r} carries no checksum")
    if checksum(out["case_toml"], groups) != stored:
        raise CheckpointError(f"checkpoint {str(path)!r} fails its checksum (damaged)")
    out.update(groups)
    return out
