"""Run output: the HDF5 files of a run (h5py: run.h5, checkpoints, calibration results) and
an XDMF file beside run.h5 for ParaView."""

from sphflume.output.hdf5 import (
    CHECKPOINT_KEEP,
    CheckpointError,
    OutputError,
    RunWriter,
    list_checkpoints,
    read_checkpoint,
    read_run,
    write_attrs,
    write_checkpoint,
)

__all__ = [
    "CHECKPOINT_KEEP",
    "CheckpointError",
    "OutputError",
    "RunWriter",
    "list_checkpoints",
    "read_checkpoint",
    "read_run",
    "write_attrs",
    "write_checkpoint",
]
