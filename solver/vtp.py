"""VTK XML PolyData (.vtp) files written with numpy alone.

A solve writes solution.vtp and links.vtp. Building them through pyvista or
VTK cost a ``hradviz solve`` of the cube 1.2 s of imports, more than the
solve; the format is a few XML elements around base64 blocks. Each array is
one zlib-compressed block (``compressor="vtkZLibDataCompressor"``,
``header_type="UInt64"``), inline: the block header and the compressed bytes
are base64-encoded separately, as VTK's reader expects of compressed data.
``hradviz.results`` reads the files with VTK's own reader.
"""
from __future__ import annotations

import base64
import zlib

import numpy as np

#: numpy dtype kind and size -> VTK XML type name
VTK_TYPES = {("f", 4): "Float32", ("f", 8): "Float64", ("i", 1): "Int8", ("i", 2): "Int16",
             ("i", 4): "Int32", ("i", 8): "Int64", ("u", 1): "UInt8", ("u", 2): "UInt16",
             ("u", 4): "UInt32", ("u", 8): "UInt64", ("b", 1): "UInt8"}
#: zlib level: level 1 writes graz's links.vtp several times faster than the default
#: for files about 10% larger
LEVEL = 1


def data_array(values, name=None):
    """One ``<DataArray>`` element holding ``values`` (n,) or (n, c), compressed, inline.

    Parameters
    ----------
    values : array_like
        Any numeric or bool dtype of ``VTK_TYPES`` (bool is written as UInt8).
    name : str, optional

    Returns
    -------
    str
    """
    values = np.ascontiguousarray(values)
    if values.dtype.kind == "b":
        values = values.astype(np.uint8)
    kind = VTK_TYPES[(values.dtype.kind, values.dtype.itemsize)]
    raw = values.astype(values.dtype.newbyteorder("<"), copy=False).tobytes()
    packed = zlib.compress(raw, LEVEL)
    header = np.array([1, len(raw), len(raw), len(packed)], "<u8").tobytes()
    text = (base64.b64encode(header) + base64.b64encode(packed)).decode("ascii")
    components = values.shape[1] if values.ndim == 2 else 1
    named = f' Name="{_escape(name)}"' if name is not None else ""
    return (f'<DataArray type="{kind}"{named} NumberOfComponents="{components}" '
            f'NumberOfTuples="{len(values)}" format="binary">{text}</DataArray>')


def polydata_bytes(points, offsets, connectivity, cell_data, field_data=None, cells="Polys"):
    """A .vtp file of one piece as bytes.

    Parameters
    ----------
    points : (m, 3) float64, m
    offsets : (c,) int64
        End of each cell's point ids in ``connectivity`` (VTK's offsets, without the 0).
    connectivity : (k,) int64
        Point ids of the cells, one after another.
    cell_data : dict of str to (c,) or (c, d) array
    field_data : dict of str to (t,) array, optional
    cells : {"Polys", "Lines"}
        What the cells are.

    Returns
    -------
    bytes
        ASCII XML.

    Examples
    --------
    >>> square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    >>> text = polydata_bytes(square, np.array([4]), np.arange(4), {"area": np.ones(1)})
    >>> text.startswith(b'<?xml version="1.0"?>')
    True
    """
    counts = {kind: len(offsets) if kind == cells else 0
              for kind in ("Verts", "Lines", "Strips", "Polys")}
    fields = "".join(data_array(v, k) for k, v in (field_data or {}).items())
    parts = ['<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" '
             'byte_order="LittleEndian" header_type="UInt64" '
             'compressor="vtkZLibDataCompressor">\n<PolyData>\n',
             f"<FieldData>{fields}</FieldData>\n" if fields else "",
             f'<Piece NumberOfPoints="{len(points)}" '
             + " ".join(f'NumberOfVerts="{n}"'.replace("Verts", kind)
                        for kind, n in counts.items()) + ">\n",
             f"<Points>{data_array(np.asarray(points, np.float64).reshape(-1, 3))}</Points>\n",
             "<CellData>" + "".join(data_array(v, k) for k, v in cell_data.items())
             + "</CellData>\n",
             f"<{cells}>{data_array(np.asarray(connectivity, np.int64), 'connectivity')}"
             f"{data_array(np.asarray(offsets, np.int64), 'offsets')}</{cells}>\n",
             "</Piece>\n</PolyData>\n</VTKFile>\n"]
    # a name outside ASCII (a surface's, in field data) becomes character references
    return "".join(parts).encode("ascii", "xmlcharrefreplace")


def _escape(name):
    """An attribute value in XML: &, <, > and the double quote escaped."""
    return (str(name).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))
