"""XDMF sidecar for the particle frames of a run's HDF5 file.

ParaView reads the frames through this file (Xdmf3 reader). It is rewritten atomically after
every frame, so that it always lists only frames that are complete on disk.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path


def write_xdmf(path: Path, h5_name: str, frames: Sequence[tuple[str, float, int, Sequence[tuple[str, int]]]]) -> None:
    """frames: (group path, time, particle count, [(field name, components), ...])."""
    out = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', "<Domain>",
           '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">']
    for group, time, n, fields in frames:
        out.append(f'<Grid Name="{group}" GridType="Uniform">')
        out.append(f'<Time Value="{time:.9g}"/>')
        out.append(f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}"/>')
        out.append('<Geometry GeometryType="XY">')
        out.append(f'<DataItem Dimensions="{n} 2" NumberType="Float" Precision="8" '
                   f'Format="HDF">{h5_name}:{group}/position</DataItem>')
        out.append("</Geometry>")
        for name, comps in fields:
            if name == "position":
                continue
            kind = "Vector" if comps == 2 else "Scalar"
            dims = f"{n} {comps}" if comps > 1 else f"{n}"
            if comps == 2:
                # ParaView wants 3-component vectors: pad with a zero z via a function item.
                out.append(f'<Attribute Name="{name}" AttributeType="{kind}" Center="Node">')
                out.append(f'<DataItem ItemType="Function" Function="JOIN($0, $1, 0*$0)" '
                           f'Dimensions="{n} 3">')
                for k in range(2):
                    out.append(f'<DataItem ItemType="HyperSlab" Dimensions="{n} 1">')
                    out.append(f'<DataItem Dimensions="3 2" Format="XML">0 {k} 1 1 {n} 1</DataItem>')
                    out.append(f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" '
                               f'Format="HDF">{h5_name}:{group}/{name}</DataItem>')
                    out.append("</DataItem>")
                out.append("</DataItem>")
                out.append("</Attribute>")
            else:
                ntype = "Int" if name in ("kind", "id") else "Float"
                out.append(f'<Attribute Name="{name}" AttributeType="{kind}" Center="Node">')
                out.append(f'<DataItem Dimensions="{dims}" NumberType="{ntype}" Precision="8" '
                           f'Format="HDF">{h5_name}:{group}/{name}</DataItem>')
                out.append("</Attribute>")
        out.append("</Grid>")
    out += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(out))
    os.replace(tmp, path)
