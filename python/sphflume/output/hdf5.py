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

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from sphflume.output.xdmf import write_xdmf

FRAME_FIELDS = ("position", "velocity", "density", "pressure", "kind", "id")


class RunWriter:
    def __init__(self, path: str | Path, *, case_toml: str, params: dict[str, Any],
                 version: str, mode: str = "w") -> None:
        self.path = Path(path)
        self.xdmf_path = self.path.with_suffix(".xdmf")
        self.file = h5py.File(self.path, mode)
        if mode == "w":
            self.file.attrs["sphflume_version"] = version
            self.file.attrs["case_toml"] = case_toml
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

    def write_frame(self, time_s: float, step: int, fields: dict[str, np.ndarray]) -> None:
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

    def append_probes(self, time_s: float, values: dict[str, np.ndarray | float]) -> None:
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

    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None:
        g = self.file.require_group(group)
        for k, v in attrs.items():
            g.attrs[k] = v
        self.file.flush()

    def write_arrays(self, group: str, arrays: dict[str, np.ndarray]) -> None:
        g = self.file.require_group(group)
        for k, v in arrays.items():
            if k in g:
                del g[k]
            g.create_dataset(k, data=np.asarray(v))
        self.file.flush()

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
        if self.file.id.valid:
            self.file.close()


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
        except OSError:
            continue  # a file cut by a crash is skipped
    return out


def write_checkpoint(folder: str | Path, *, step: int, time_s: float, case_toml: str,
                     version: str, groups: Mapping[str, Mapping[str, Any] | None],
                     keep: int = CHECKPOINT_KEEP) -> Path:
    """Write a checkpoint atomically (a temporary file renamed) and prune all but the newest
    ``keep``. ``groups``: name -> {key: value}; arrays (and lists) become datasets, scalars
    attributes; a None group is left out."""
    d = checkpoint_dir(folder)
    d.mkdir(parents=True, exist_ok=True)
    final = d / f"ckpt-{step:010d}.h5"
    tmp = d / (final.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["case_toml"] = case_toml
        f.attrs["sphflume_version"] = version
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
        f.attrs["complete"] = 1
    os.replace(tmp, final)
    for old in list_checkpoints(folder)[:-keep]:
        old.unlink(missing_ok=True)
    return final


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint as {"case_toml", "time", "step", <group>: {key: value}}."""
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        for name, g in f.items():
            values: dict[str, Any] = {k: g[k][()] for k in g}
            values.update({k: g.attrs[k] for k in g.attrs})
            out[name] = values
        text = f.attrs["case_toml"]
        out["case_toml"] = text.decode() if isinstance(text, bytes) else str(text)
        out["time"] = float(f.attrs["time"])
        out["step"] = int(f.attrs["step"])
    return out
