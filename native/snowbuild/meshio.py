"""Readers for the mesh files a scene may name: Wavefront OBJ, PLY and OFF.

No mesh library is packaged by Debian for this Python (trimesh, meshio and openmesh are not), so these are
small readers on plain numpy. Each returns the polygons as::

    (vertices, triangles, quads)
    vertices   float64 array (N, 3)
    triangles  int64 array (M, 3)   vertex indices, 0-based
    quads      int64 array (K, 4)

Polygons with more than four corners are fan-triangulated (corner 0 to each later edge), which is exact for
the convex polygons that modelling tools write. Coordinates are taken as they are: no unit or axis
conversion (a scene is in metres, Z up).

What each reader understands:

* OBJ: ``v x y z [w]`` (``w`` and any vertex colours after it are ignored), ``f`` with corners written as
  ``i``, ``i/t``, ``i//n`` or ``i/t/n``, negative (relative) indices, ``#`` comments, ``\\`` line
  continuations. Other statements (``vt``, ``vn``, ``o``, ``g``, ``s``, ``usemtl``, ``mtllib``, ``l``, ...)
  are ignored.
* PLY: ``format ascii 1.0``, ``binary_little_endian 1.0`` and ``binary_big_endian 1.0``; the ``vertex``
  element's ``x y z`` properties and the ``face`` element's list property ``vertex_indices`` (or
  ``vertex_index``). Other elements and properties are read past and ignored.
* OFF: ``OFF`` (also ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``) with the counts on the header line or on
  the next one, ``#`` comments and blank lines anywhere, one vertex or face per line; extra values on a
  line (colours, normals) are ignored. Binary OFF is not supported.

Malformed input raises ``ValueError`` whose message starts with the file name and says what is wrong and,
for the text formats, on which line.
"""

from __future__ import annotations

import os
from typing import Iterable

import numpy as np

__all__ = ["MeshFileError", "SUPPORTED_EXTENSIONS", "read_mesh", "read_obj", "read_off", "read_ply", "polygons_to_arrays"]

MeshArrays = tuple[np.ndarray, np.ndarray, np.ndarray]


class _Polygons:
    """Accumulates polygons by corner count and triangulates n-gons."""

    def __init__(self) -> None:
        self.tris: list[tuple[int, ...]] = []
        self.quads: list[tuple[int, ...]] = []

    def add(self, corners: tuple[int, ...] | list[int]) -> None:
        n = len(corners)
        if n == 3:
            self.tris.append(tuple(corners))
        elif n == 4:
            self.quads.append(tuple(corners))
        else:  # n > 4: fan
            c0 = corners[0]
            for i in range(1, n - 1):
                self.tris.append((c0, corners[i], corners[i + 1]))

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.array(self.tris, dtype=np.int64).reshape(-1, 3)
        q = np.array(self.quads, dtype=np.int64).reshape(-1, 4)
        return t, q


def polygons_to_arrays(faces: Iterable[Iterable[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Split 0-based polygons into (triangles (M, 3), quads (K, 4)), fan-triangulating n-gons.

    Raises ValueError for a polygon with fewer than three corners.
    """
    polys = _Polygons()
    for i, f in enumerate(faces):
        corners = [int(c) for c in f]
        if len(corners) < 3:
            raise ValueError(f"face {i} has {len(corners)} corners; a polygon needs at least 3")
        polys.add(corners)
    return polys.arrays()


class MeshFileError(ValueError):
    """A mesh file is malformed; the message starts with 'FILE[:LINE]: '."""


def _fail(path: str, what: str, line: int | None = None) -> MeshFileError:
    where = f"{path}:{line}" if line is not None else path
    return MeshFileError(f"{where}: {what}")


# Parsing a text mesh takes about 28 times the file's size in Python objects (a 27 MiB OFF peaked at
# 750 MiB), so a text file is refused before it is read where that would pass the memory budget that
# scan conversion keeps by default; binary PLY is parsed by numpy at about its own size.
TEXT_PARSE_FACTOR = 32
MEMORY_BUDGET_BYTES = 8 << 30


def _check_text_budget(path: str, size: int) -> None:
    if size * TEXT_PARSE_FACTOR > MEMORY_BUDGET_BYTES:
        raise _fail(path, f"a text mesh of {size / 2**20:.0f} MiB would take about "
                          f"{size * TEXT_PARSE_FACTOR / 2**30:.0f} GiB to read, over the "
                          f"{MEMORY_BUDGET_BYTES >> 30} GiB memory budget; save it as binary PLY")


def _check_no_nul(path: str, data: bytes, offset: int = 0) -> None:
    nul = data.find(b"\0", offset)
    if nul >= 0:
        raise _fail(path, f"byte {nul} is NUL: this is not a text mesh file (a binary or damaged file "
                          f"with a text mesh's extension?)")


def _read_text(path: str) -> str:
    with open(path, "rb") as f:
        _check_text_budget(path, os.fstat(f.fileno()).st_size)
        data = f.read()
    _check_no_nul(path, data)
    return data.decode("utf-8", errors="replace")


def _check_finite(path: str, verts: np.ndarray, lines: list[int] | None = None) -> None:
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        line = lines[i] if lines is not None else None
        raise _fail(path, f"vertex {i} has a NaN or infinite coordinate", line)


# ---- OBJ ------------------------------------------------------------------------------------------


def read_obj(path: str | os.PathLike) -> MeshArrays:
    """Read a Wavefront OBJ file; see the module docstring for what is understood."""
    path = os.fspath(path)
    text = _read_text(path)
    verts: list[tuple[float, float, float]] = []
    vert_lines: list[int] = []
    polys = _Polygons()
    face_lines: list[int] = []  # line of each polygon's first output face, for index errors
    pending = ""
    pending_start = 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].rstrip()
        if line.endswith("\\"):
            if not pending:
                pending_start = lineno
            pending += line[:-1] + " "
            continue
        if pending:
            line = pending + line
            pending = ""
            at = pending_start
        else:
            at = lineno
        tokens = line.split()
        if not tokens:
            continue
        key = tokens[0]
        if key == "v":
            if len(tokens) < 4:
                raise _fail(path, f"vertex needs 3 coordinates, got {len(tokens) - 1}", at)
            try:
                verts.append((float(tokens[1]), float(tokens[2]), float(tokens[3])))
            except ValueError:
                raise _fail(path, f"vertex coordinates must be numbers, got {' '.join(tokens[1:4])!r}",
                            at) from None
            vert_lines.append(at)
        elif key == "f":
            n_verts = len(verts)
            corners: list[int] = []
            if len(tokens) < 4:
                raise _fail(path, f"face needs at least 3 corners, got {len(tokens) - 1}", at)
            for tok in tokens[1:]:
                head = tok.split("/", 1)[0]
                try:
                    idx = int(head)
                except ValueError:
                    raise _fail(path, f"face corner {tok!r} is not a vertex index", at) from None
                if idx > 0:
                    k = idx - 1
                elif idx < 0:
                    k = n_verts + idx
                else:
                    raise _fail(path, "face uses vertex index 0; OBJ indices start at 1 (or are negative)",
                                at)
                if not 0 <= k < n_verts:
                    raise _fail(path, f"face uses vertex {idx} but only {n_verts} vertices are defined "
                                      f"before this line", at)
                corners.append(k)
            polys.add(corners)
            face_lines.append(at)
        # every other statement (vt, vn, vp, o, g, s, usemtl, mtllib, l, p, ...) carries nothing we use
    if pending:
        raise _fail(path, "file ends inside a '\\' line continuation", pending_start)
    if not verts:
        raise _fail(path, "no vertices ('v' lines) found; is this an OBJ file?")
    if not face_lines:
        raise _fail(path, "no faces ('f' lines) found; only polygon meshes can be used")
    v = np.array(verts, dtype=np.float64).reshape(-1, 3)
    _check_finite(path, v, vert_lines)
    t, q = polys.arrays()
    return v, t, q


# ---- OFF ------------------------------------------------------------------------------------------


def read_off(path: str | os.PathLike) -> MeshArrays:
    """Read an ASCII OFF file; see the module docstring for what is understood."""
    path = os.fspath(path)
    text = _read_text(path)
    lines = [(i, ln.split("#", 1)[0].split()) for i, ln in enumerate(text.splitlines(), start=1)]
    lines = [(i, toks) for i, toks in lines if toks]
    if not lines:
        raise _fail(path, "empty file; expected an 'OFF' header")
    pos = 0
    hline, header = lines[0]
    keyword = header[0]
    valid = ("OFF", "COFF", "NOFF", "CNOFF", "STOFF", "STCOFF", "STNOFF", "STCNOFF")
    if keyword.upper() not in valid:
        # OFF files written without the optional keyword start right at the counts.
        if len(header) == 3 and all(tok.isdigit() for tok in header):
            counts_tokens, cline = header, hline
            pos = 1
        else:
            raise _fail(path, f"expected an 'OFF' header, got {keyword!r}", hline)
    else:
        if "BINARY" in (t.upper() for t in header[1:]):
            raise _fail(path, "binary OFF is not supported; save it as ASCII OFF", hline)
        if len(header) > 1:
            counts_tokens, cline = header[1:], hline
            pos = 1
        else:
            if len(lines) < 2:
                raise _fail(path, "missing the vertex, face and edge counts after 'OFF'", hline)
            cline, counts_tokens = lines[1]
            pos = 2
    try:
        counts = [int(t) for t in counts_tokens[:3]]
    except ValueError:
        raise _fail(path, f"counts must be integers 'vertices faces edges', got "
                          f"{' '.join(counts_tokens)!r}", cline) from None
    if len(counts) < 2:
        raise _fail(path, "expected the counts 'vertices faces [edges]'", cline)
    nv, nf = counts[0], counts[1]
    if nv < 0 or nf < 0:
        raise _fail(path, f"negative counts {nv} vertices, {nf} faces", cline)
    if len(lines) - pos < nv + nf:
        have = len(lines) - pos
        raise _fail(path, f"the header announces {nv} vertices and {nf} faces but the file has only "
                          f"{have} data lines after it")
    if len(lines) - pos > nv + nf:
        extra = len(lines) - pos - nv - nf
        raise _fail(path, f"the header announces {nv} vertices and {nf} faces but {extra} more data lines "
                          f"follow them; fix the counts (or the file was cut and joined)", lines[pos + nv + nf][0])
    verts = np.empty((nv, 3), dtype=np.float64)
    vlines = []
    for k in range(nv):
        lineno, toks = lines[pos + k]
        if len(toks) < 3:
            raise _fail(path, f"vertex {k} needs 3 coordinates, got {len(toks)}", lineno)
        try:
            verts[k] = (float(toks[0]), float(toks[1]), float(toks[2]))
        except ValueError:
            raise _fail(path, f"vertex {k} coordinates must be numbers, got {' '.join(toks[:3])!r}",
                        lineno) from None
        vlines.append(lineno)
    _check_finite(path, verts, vlines)
    pos += nv
    polys = _Polygons()
    for k in range(nf):
        lineno, toks = lines[pos + k]
        try:
            n = int(toks[0])
            corners = [int(t) for t in toks[1:n + 1]] if n >= 3 else []
        except ValueError:
            raise _fail(path, f"face {k} must be integers 'n i1 ... in', got {' '.join(toks)!r}",
                        lineno) from None
        if n < 3:
            raise _fail(path, f"face {k} has {n} corners; a polygon needs at least 3", lineno)
        if len(corners) < n:
            raise _fail(path, f"face {k} announces {n} corners but lists {len(toks) - 1}", lineno)
        for c in corners:
            if not 0 <= c < nv:
                raise _fail(path, f"face {k} uses vertex {c} but the file has {nv} vertices (0-based)",
                            lineno)
        polys.add(corners)
    if nf == 0:
        raise _fail(path, "no faces; only polygon meshes can be used")
    t, q = polys.arrays()
    return verts, t, q


# ---- PLY ------------------------------------------------------------------------------------------

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


class _PlyProperty:
    def __init__(self, name: str, dtype: str, count_dtype: str | None = None) -> None:
        self.name = name
        self.dtype = dtype  # value type
        self.count_dtype = count_dtype  # list length type, or None for a scalar

    @property
    def is_list(self) -> bool:
        return self.count_dtype is not None


class _PlyElement:
    def __init__(self, name: str, count: int, line: int) -> None:
        self.name = name
        self.count = count
        self.line = line
        self.props: list[_PlyProperty] = []


def _ply_header(path: str, data: bytes) -> tuple[str, list[_PlyElement], int]:
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise _fail(path, "not a PLY file: it must start with 'ply' and have an 'end_header' line")
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    header = data[:end].decode("ascii", errors="replace").splitlines()
    fmt = None
    elements: list[_PlyElement] = []
    for lineno, raw in enumerate(header, start=1):
        toks = raw.split()
        if not toks or toks[0] in ("ply", "comment", "obj_info"):
            continue
        if toks[0] == "format":
            if len(toks) < 2 or toks[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise _fail(path, f"unsupported PLY format {' '.join(toks[1:])!r}; expected ascii, "
                                  f"binary_little_endian or binary_big_endian", lineno)
            fmt = toks[1]
        elif toks[0] == "element":
            if len(toks) != 3 or not toks[2].isdigit():
                raise _fail(path, f"bad element line {raw.strip()!r}; expected 'element NAME COUNT'", lineno)
            elements.append(_PlyElement(toks[1], int(toks[2]), lineno))
        elif toks[0] == "property":
            if not elements:
                raise _fail(path, "property before any element", lineno)
            if len(toks) >= 2 and toks[1] == "list":
                if len(toks) != 5 or toks[2] not in _PLY_TYPES or toks[3] not in _PLY_TYPES:
                    raise _fail(path, f"bad list property {raw.strip()!r}; expected "
                                      f"'property list COUNT_TYPE VALUE_TYPE NAME'", lineno)
                if _PLY_TYPES[toks[2]][0] == "f":
                    raise _fail(path, f"list count type must be an integer type, got {toks[2]!r}", lineno)
                elements[-1].props.append(_PlyProperty(toks[4], _PLY_TYPES[toks[3]], _PLY_TYPES[toks[2]]))
            else:
                if len(toks) != 3 or toks[1] not in _PLY_TYPES:
                    raise _fail(path, f"bad property {raw.strip()!r}; expected 'property TYPE NAME' with "
                                      f"TYPE one of {', '.join(sorted(set(_PLY_TYPES)))}", lineno)
                elements[-1].props.append(_PlyProperty(toks[2], _PLY_TYPES[toks[1]]))
        else:
            raise _fail(path, f"unknown PLY header line {raw.strip()!r}", lineno)
    if fmt is None:
        raise _fail(path, "PLY header has no 'format' line")
    return fmt, elements, body_start


def _ply_scalar_dtype(el: _PlyElement, order: str) -> np.dtype:
    return np.dtype([(f"p{i}", order + p.dtype) for i, p in enumerate(el.props)])


def _ply_read_binary(path: str, data: bytes, offset: int, el: _PlyElement, order: str,
                     ) -> tuple[dict[str, object], int]:
    """Return ({prop name: array or list of arrays}, new offset) for one binary element."""
    n = el.count
    if not any(p.is_list for p in el.props):
        dt = _ply_scalar_dtype(el, order)
        need = dt.itemsize * n
        if offset + need > len(data):
            raise _fail(path, f"file ends inside element '{el.name}' ({n} records of {dt.itemsize} bytes)")
        rec = np.frombuffer(data, dtype=dt, count=n, offset=offset)
        return {p.name: rec[f"p{i}"] for i, p in enumerate(el.props)}, offset + need
    # Fast path: the element is exactly one list (the usual face element) with the same length everywhere.
    if len(el.props) == 1 and n > 0:
        p = el.props[0]
        cdt = np.dtype(order + p.count_dtype)
        if offset + cdt.itemsize > len(data):
            raise _fail(path, f"file ends inside element '{el.name}'")
        k = int(np.frombuffer(data, dtype=cdt, count=1, offset=offset)[0])
        dt = np.dtype([("n", cdt), ("v", order + p.dtype, (k,))]) if k > 0 else None
        if dt is not None and offset + dt.itemsize * n <= len(data):
            rec = np.frombuffer(data, dtype=dt, count=n, offset=offset)
            if (rec["n"] == k).all():
                return {p.name: rec["v"]}, offset + dt.itemsize * n
    # General path: record by record.
    out: dict[str, list] = {p.name: [] for p in el.props}
    for r in range(n):
        for p in el.props:
            if p.is_list:
                cdt = np.dtype(order + p.count_dtype)
                if offset + cdt.itemsize > len(data):
                    raise _fail(path, f"file ends inside element '{el.name}' record {r}")
                k = int(np.frombuffer(data, dtype=cdt, count=1, offset=offset)[0])
                offset += cdt.itemsize
                vdt = np.dtype(order + p.dtype)
                if k < 0 or offset + vdt.itemsize * k > len(data):
                    raise _fail(path, f"file ends inside element '{el.name}' record {r}")
                out[p.name].append(np.frombuffer(data, dtype=vdt, count=k, offset=offset))
                offset += vdt.itemsize * k
            else:
                vdt = np.dtype(order + p.dtype)
                if offset + vdt.itemsize > len(data):
                    raise _fail(path, f"file ends inside element '{el.name}' record {r}")
                out[p.name].append(np.frombuffer(data, dtype=vdt, count=1, offset=offset)[0])
                offset += vdt.itemsize
    return out, offset  # type: ignore[return-value]


def _ply_read_ascii(path: str, lines: list[tuple[int, list[str]]], pos: int, el: _PlyElement,
                    ) -> tuple[dict[str, list], int]:
    out: dict[str, list] = {p.name: [] for p in el.props}
    for r in range(el.count):
        if pos >= len(lines):
            raise _fail(path, f"file ends after {r} of the {el.count} '{el.name}' records the header announces")
        lineno, toks = lines[pos]
        pos += 1
        i = 0
        try:
            for p in el.props:
                if p.is_list:
                    k = int(toks[i])
                    if k < 0 or i + 1 + k > len(toks):
                        raise _fail(path, f"'{el.name}' record {r}: list '{p.name}' announces {k} values but "
                                          f"the line has {len(toks) - i - 1}", lineno)
                    vals = toks[i + 1:i + 1 + k]
                    out[p.name].append([float(v) if p.dtype[0] == "f" else int(v) for v in vals])
                    i += 1 + k
                else:
                    if i >= len(toks):
                        raise _fail(path, f"'{el.name}' record {r} has too few values for property "
                                          f"'{p.name}'", lineno)
                    out[p.name].append(float(toks[i]) if p.dtype[0] == "f" else int(toks[i]))
                    i += 1
        except MeshFileError:
            raise
        except ValueError:
            raise _fail(path, f"'{el.name}' record {r}: values must be numbers of the declared types, got "
                              f"{' '.join(toks)!r}", lineno) from None
    return out, pos


def read_ply(path: str | os.PathLike) -> MeshArrays:
    """Read a PLY file (ascii or binary); see the module docstring for what is understood."""
    path = os.fspath(path)
    with open(path, "rb") as f:
        data = f.read()
    fmt, elements, body = _ply_header(path, data)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise _fail(path, "PLY header has no 'vertex' element")
    if "face" not in names:
        raise _fail(path, "PLY header has no 'face' element; only polygon meshes can be used")
    vertex_el = elements[names.index("vertex")]
    face_el = elements[names.index("face")]
    vprops = [p.name for p in vertex_el.props]
    for axis in "xyz":
        if axis not in vprops:
            raise _fail(path, f"the vertex element has no '{axis}' property (it has {', '.join(vprops) or 'none'})",
                        vertex_el.line)
    face_prop = next((p for p in face_el.props if p.name in ("vertex_indices", "vertex_index")), None)
    if face_prop is None or not face_prop.is_list:
        raise _fail(path, "the face element has no list property 'vertex_indices' (or 'vertex_index')",
                    face_el.line)
    if face_prop.dtype[0] == "f":
        raise _fail(path, f"face property '{face_prop.name}' must have an integer value type", face_el.line)

    values: dict[str, dict[str, object]] = {}
    if fmt == "ascii":
        _check_text_budget(path, len(data) - body)
        _check_no_nul(path, data, body)
        text = data[body:].decode("ascii", errors="replace")
        header_lines = data[:body].count(b"\n")
        lines = [(header_lines + i, ln.split()) for i, ln in enumerate(text.splitlines(), start=1)]
        lines = [(i, t) for i, t in lines if t]
        pos = 0
        for el in elements:
            values[el.name], pos = _ply_read_ascii(path, lines, pos, el)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        offset = body
        for el in elements:
            values[el.name], offset = _ply_read_binary(path, data, offset, el, order)

    vv = values["vertex"]
    verts = np.stack([np.asarray(vv[a], dtype=np.float64).reshape(-1) for a in "xyz"], axis=1)
    verts = verts.reshape(-1, 3)
    _check_finite(path, verts)
    nv = len(verts)
    faces = values["face"][face_prop.name]
    polys = _Polygons()
    if isinstance(faces, np.ndarray) and faces.ndim == 2:  # uniform binary fast path
        arr = faces.astype(np.int64)
        if arr.shape[1] < 3:
            raise _fail(path, f"faces have {arr.shape[1]} corners; a polygon needs at least 3")
        bad = (arr < 0) | (arr >= nv)
        if bad.any():
            f = int(np.argmax(bad.any(axis=1)))
            raise _fail(path, f"face {f} uses vertex {int(arr[f][bad[f]][0])} but the file has {nv} vertices")
        if arr.shape[1] == 3:
            return verts, arr, np.zeros((0, 4), np.int64)
        if arr.shape[1] == 4:
            return verts, np.zeros((0, 3), np.int64), arr
        faces = list(arr)
    for f, corners in enumerate(faces):  # type: ignore[arg-type]
        c = [int(x) for x in corners]
        if len(c) < 3:
            raise _fail(path, f"face {f} has {len(c)} corners; a polygon needs at least 3")
        for x in c:
            if not 0 <= x < nv:
                raise _fail(path, f"face {f} uses vertex {x} but the file has {nv} vertices")
        polys.add(c)
    if face_el.count == 0:
        raise _fail(path, "no faces; only polygon meshes can be used")
    t, q = polys.arrays()
    return verts, t, q


# ---- dispatch -------------------------------------------------------------------------------------

_READERS = {".obj": read_obj, ".ply": read_ply, ".off": read_off}
SUPPORTED_EXTENSIONS = tuple(sorted(_READERS))


def read_mesh(path: str | os.PathLike) -> MeshArrays:
    """Read a mesh file by its extension (.obj, .ply, .off; case-insensitive).

    Returns (vertices float64 (N, 3), triangles int64 (M, 3), quads int64 (K, 4)). Raises ValueError for an
    unknown extension or malformed contents, OSError when the file cannot be read.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    reader = _READERS.get(ext)
    if reader is None:
        raise MeshFileError(f"{path}: unknown mesh file type {ext or '(no extension)'!r}; supported: "
                         f"{', '.join(SUPPORTED_EXTENSIONS)}")
    return reader(path)

