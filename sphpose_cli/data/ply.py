"""PLY meshes and point sets (ASCII and binary), as BOP, LINEMOD and YCB conversions need them.

The reader takes any vertex properties (x, y, z, nx.., red/green/blue[/alpha], texture_u/v) and a
``vertex_indices`` face list; it keeps the file's units (BOP: mm). ``comment TextureFile NAME``
is returned as ``texture_file``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sphpose_cli.errors import InputError
from sphpose_cli.utils.atomic import atomic_path

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


@dataclass
class PlyData:
    """A PLY's content, in the file's units.

    vertices: (N, 3) float64; faces: (M, 3) int64 or None; normals: (N, 3) or None;
    colors: (N, 3) uint8 RGB or None; uv: (N, 2) float64 or None; texture_file: str or None.
    """

    vertices: np.ndarray
    faces: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    uv: np.ndarray | None = None
    texture_file: str | None = None


def read_ply(path: str | Path) -> PlyData:
    """Read a PLY file. Bad or truncated files raise :class:`InputError` naming the file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read PLY ({exc.strerror})") from None
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise InputError(path, "not a PLY file (no 'ply' magic or 'end_header')")
    header = raw[:end].decode("ascii", errors="replace").splitlines()
    body_start = raw.index(b"\n", end) + 1
    fmt, elements, texture_file = None, [], None
    for line in header[1:]:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "comment" and len(parts) >= 3 and parts[1] == "TextureFile":
            texture_file = " ".join(parts[2:])
        elif parts[0] == "element":
            elements.append({"name": parts[1], "count": int(parts[2]), "props": []})
        elif parts[0] == "property":
            if not elements:
                raise InputError(path, "property before any element in PLY header")
            if parts[1] == "list":
                elements[-1]["props"].append((parts[4], "list", _PLY_TYPES[parts[2]], _PLY_TYPES[parts[3]]))
            else:
                elements[-1]["props"].append((parts[2], _PLY_TYPES[parts[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(path, f"unsupported PLY format {fmt!r}")
    data = {}
    try:
        if fmt == "ascii":
            tokens = raw[body_start:].split()
            pos = 0
            for el in elements:
                pos = _read_ascii_element(el, tokens, pos, data)
        else:
            endian = "<" if fmt == "binary_little_endian" else ">"
            pos = body_start
            for el in elements:
                pos = _read_binary_element(el, raw, pos, endian, data)
    except (IndexError, ValueError) as exc:
        raise InputError(path, f"truncated or malformed PLY body ({exc})") from None
    if "vertex" not in data:
        raise InputError(path, "PLY has no vertex element")
    v = data["vertex"]
    if not all(k in v for k in ("x", "y", "z")):
        raise InputError(path, "PLY vertices lack x, y, z")
    out = PlyData(vertices=np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64), texture_file=texture_file)
    if all(k in v for k in ("nx", "ny", "nz")):
        out.normals = np.stack([v["nx"], v["ny"], v["nz"]], 1).astype(np.float64)
    if all(k in v for k in ("red", "green", "blue")):
        out.colors = np.stack([v["red"], v["green"], v["blue"]], 1).astype(np.uint8)
    for u, w in (("texture_u", "texture_v"), ("u", "v"), ("s", "t")):
        if u in v and w in v:
            out.uv = np.stack([v[u], v[w]], 1).astype(np.float64)
            break
    faces = data.get("face", {}).get("vertex_indices", data.get("face", {}).get("vertex_index"))
    if faces is not None and len(faces):
        out.faces = np.asarray(faces, dtype=np.int64)
        if out.faces.min() < 0 or out.faces.max() >= len(out.vertices):
            raise InputError(path, "face index out of range")
    return out


def _read_ascii_element(el, tokens, pos, data):
    cols = {p[0]: [] for p in el["props"]}
    simple = all(p[1] != "list" for p in el["props"])
    n = el["count"]
    if simple:
        k = len(el["props"])
        arr = np.array(tokens[pos:pos + n * k], dtype=np.float64)
        if arr.size != n * k:
            raise ValueError(f"expected {n} {el['name']} rows")
        arr = arr.reshape(n, k)
        data[el["name"]] = {p[0]: arr[:, i] for i, p in enumerate(el["props"])}
        return pos + n * k
    for _ in range(n):
        for p in el["props"]:
            if p[1] == "list":
                cnt = int(tokens[pos]); pos += 1
                cols[p[0]].append([int(t) for t in tokens[pos:pos + cnt]]); pos += cnt
            else:
                cols[p[0]].append(float(tokens[pos])); pos += 1
    data[el["name"]] = {k: _triangulate(v) if isinstance(v[0] if v else None, list) else np.array(v)
                        for k, v in cols.items()}
    return pos


def _triangulate(polys: list[list[int]]) -> np.ndarray:
    """Fan-triangulate polygons (triangles pass through)."""
    tris = []
    for p in polys:
        for i in range(1, len(p) - 1):
            tris.append((p[0], p[i], p[i + 1]))
    return np.array(tris, dtype=np.int64).reshape(-1, 3)


def _read_binary_element(el, raw, pos, endian, data):
    n = el["count"]
    if all(p[1] != "list" for p in el["props"]):
        dt = np.dtype([(p[0], endian + p[1]) for p in el["props"]])
        arr = np.frombuffer(raw, dtype=dt, count=n, offset=pos)
        data[el["name"]] = {p[0]: arr[p[0]].astype(np.float64) for p in el["props"]}
        return pos + n * dt.itemsize
    cols = {p[0]: [] for p in el["props"]}
    for _ in range(n):
        for p in el["props"]:
            if p[1] == "list":
                cdt, idt = np.dtype(endian + p[2]), np.dtype(endian + p[3])
                cnt = int(np.frombuffer(raw, cdt, 1, pos)[0]); pos += cdt.itemsize
                cols[p[0]].append(np.frombuffer(raw, idt, cnt, pos).tolist()); pos += cnt * idt.itemsize
            else:
                dt = np.dtype(endian + p[1])
                cols[p[0]].append(float(np.frombuffer(raw, dt, 1, pos)[0])); pos += dt.itemsize
    data[el["name"]] = {k: _triangulate(v) if (v and isinstance(v[0], list)) else np.array(v) for k, v in cols.items()}
    return pos


def write_ply(path: str | Path, ply: PlyData, binary: bool = True) -> None:
    """Atomically write a PLY (BOP style: x,y,z[,nx,ny,nz][,red,green,blue][,texture_u,texture_v])."""
    v = np.asarray(ply.vertices, dtype=np.float32)
    n = len(v)
    fields = [("x", "f4"), ("y", "f4"), ("z", "f4")]
    cols = [v[:, 0], v[:, 1], v[:, 2]]
    if ply.normals is not None:
        fields += [("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
        cols += [ply.normals[:, i].astype(np.float32) for i in range(3)]
    if ply.colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        cols += [ply.colors[:, i].astype(np.uint8) for i in range(3)]
    if ply.uv is not None:
        fields += [("texture_u", "f4"), ("texture_v", "f4")]
        cols += [ply.uv[:, i].astype(np.float32) for i in range(2)]
    names = {"f4": "float", "u1": "uchar"}
    faces = None if ply.faces is None else np.asarray(ply.faces, dtype=np.int32)
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0"]
    if ply.texture_file:
        head.append(f"comment TextureFile {ply.texture_file}")
    head.append(f"element vertex {n}")
    head += [f"property {names[t]} {name}" for name, t in fields]
    if faces is not None:
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    head.append("end_header")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        if binary:
            rec = np.empty(n, dtype=np.dtype([(name, "<" + t) for name, t in fields]))
            for (name, _), c in zip(fields, cols):
                rec[name] = c
            fh.write(rec.tobytes())
            if faces is not None:
                frec = np.empty(len(faces), dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
                frec["n"] = 3
                frec["i"] = faces
                fh.write(frec.tobytes())
        else:
            for i in range(n):
                fh.write((" ".join(_fmt(c[i]) for c in cols) + "\n").encode())
            if faces is not None:
                for f in faces:
                    fh.write(f"3 {f[0]} {f[1]} {f[2]}\n".encode())


def _fmt(x) -> str:
    return str(int(x)) if np.issubdtype(type(x), np.integer) else f"{float(x):.6f}"
