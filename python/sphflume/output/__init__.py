"""Run output: one HDF5 file per run (h5py) and an XDMF file beside it for ParaView."""

from sphflume.output.hdf5 import RunWriter, read_run

__all__ = ["RunWriter", "read_run"]
