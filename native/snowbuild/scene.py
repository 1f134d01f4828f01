"""Scene files: the objects snow falls on and the settings of a bake, as one small JSON file.

A scene is in metres, Z up (gravity is -Z). Its schema (see also SCENE_FORMAT.md beside this module)::

    {
      "objects": [
        {"name": "statue", "mesh": "meshes/statue.obj",            # .obj, .ply or .off
         "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]},
        {"name": "ground", "primitive": "plane", "size": 4},
        {"name": "crate", "primitive": "box", "size": [0.4, 0.4, 0.3], "matrix": ...},
        {"name": "ball", "primitive": "sphere", "radius": 0.3, "segments": 48}
      ],
      "settings": {"voxel_size": 0.02, "temperature": -5, "radius": 0.05, "snowfall": 0.01, "alpha": 0.8,
                   "terminal_speed": 1.0, "buffer_size": 128, "seed": 0, "frames": 24}
    }

Objects (at least one; names unique and non-empty):

* ``name`` (str): shown in every message about the object.
* exactly one of
    - ``mesh`` (str): a mesh file; a relative path is relative to the folder of the scene file. Read by
      :mod:`snowbuild.meshio` (OBJ, PLY, OFF).
    - ``primitive`` (str): ``"plane"`` (``size``: edge length, or ``[x, y]``; default 2; a square in the XY
      plane at z = 0, open, as a Blender ground plane), ``"box"`` (``size``: edge length or ``[x, y, z]``;
      default 1; centred on the origin) or ``"sphere"`` (``radius``, default 1, centred on the origin;
      ``segments`` around, default 48, with half as many rings).
      Their meshes are public: :func:`plane_mesh`, :func:`box_mesh`, :func:`sphere_mesh`.
* ``matrix`` (optional, default identity): the 4x4 object-to-world matrix, row-major as Blender's
  ``matrix_world`` prints (translation in the last column), finite, affine (last row ``0 0 0 1``) and not
  singular. World vertex = matrix @ (x, y, z, 1).
* ``role`` (optional, one of :data:`ROLES`, default ``"receive"``): ``"block"`` blocks snow and wind but
  holds no snow (what lands on its bare surface slides off), ``"ignore"`` is left out of the bake.
* ``stick_weights`` (optional, receiving objects only): one weight on [0, 1] per vertex; a face holds snow
  when all its corners weigh at least STICK_WEIGHT_THRESHOLD (:func:`face_sticks`), the others shed it.

Settings (all optional; unknown keys are refused with the list of valid ones): ``voxel_size`` and
``frames``, and every field of :class:`snowbuild.BuildupSettings`. Their kinds, defaults, ranges and
units are :func:`settings_schema`'s (the engine's own table); SCENE_FORMAT.md prints it.

Top-level keys other than ``objects`` and ``settings`` are refused, except ``comment`` (any value).

Errors are ``ValueError`` whose message names the scene file, the object or setting, and the fix.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from . import _core
from . import meshio

__all__ = [
    "ROLES",
    "SCENE_SETTINGS",
    "SETTING_CHOICES",
    "face_sticks",
    "settings_schema",
    "settings_table_markdown",
    "Scene",
    "SceneObject",
    "buildup_settings",
    "buildup_setting_names",
    "geometry_digest",
    "load_scene",
    "scene_from_dict",
    "valid_setting_names",
    "validate_settings",
]

# ---- settings -------------------------------------------------------------------------------------

# The scene's own settings. Every other setting is a row of the engine's table (_core.settings_schema(),
# declared once in native/engine/include/snow/SettingsSchema.h): its kind, default, inclusive range,
# unit and doc come from there, so this module, the command line, the add-on's panel and SCENE_FORMAT.md
# cannot disagree with the engine (tests/test_settings_schema.py holds the copies to it).
MAX_FRAMES = 1_000_000  # the last frame a bake may reach, from a scene file or a command line
# Metres: a world coordinate must stay far inside float32 (the engine's vertices) and the grids' index range.
MAX_COORDINATE = 1e9
MAX_SCENE_FILE_BYTES = 16 << 20
_SCENE_ROWS = (
    {"name": "voxel_size", "kind": "float", "default": 0.02, "min": 1e-4, "max": 10.0, "unit": "m",
     "doc": "voxel edge of the level sets", "cached": True, "choices": (), "range": "[0.0001, 10] m"},
    {"name": "frames", "kind": "int", "default": 24, "min": 0, "max": MAX_FRAMES, "unit": "",
     "doc": "frames 1..frames are baked; --frames overrides", "cached": False, "choices": (),
     "range": f"[0, {MAX_FRAMES}]"},
)
SCENE_SETTINGS = tuple(row["name"] for row in _SCENE_ROWS)  # settings of the scene, not of BuildupSettings


def settings_schema() -> tuple[dict[str, Any], ...]:
    """Every setting a scene takes, in documentation order: the scene's own, then the engine's. Each is a
    dict with name, kind ("float", "int" or "choice"), default, min and max (inclusive; numbers only),
    unit, doc, cached (whether a baked cache depends on it), choices and range (as messages print it)."""
    return _SCENE_ROWS + tuple(_core.settings_schema())


def _rows() -> dict[str, dict[str, Any]]:
    return {row["name"]: row for row in settings_schema()}


SETTING_CHOICES: dict[str, tuple[str, ...]] = {
    row["name"]: tuple(row["choices"]) for row in _core.settings_schema() if row["kind"] == "choice"}


def buildup_setting_names() -> tuple[str, ...]:
    """The fields of snowbuild.BuildupSettings, in the engine's order."""
    return tuple(row["name"] for row in _core.settings_schema())


def valid_setting_names() -> tuple[str, ...]:
    return tuple(row["name"] for row in settings_schema())


def _check_value(key: str, value: Any, kind: str, where: str) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where}: setting '{key}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{where}: setting '{key}' must be finite, got {value!r}")
    if kind == "int":
        if isinstance(value, float):
            if not value.is_integer():
                raise ValueError(f"{where}: setting '{key}' must be a whole number, got {value!r}")
            value = int(value)
        return int(value)
    return float(value)


def short_number(v: Any) -> str:
    """A number as a message prints it: a 300-digit integer as 1e+300, not digit by digit."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**15:
        return f"{float(v):.6g}" if abs(v) < 10**308 else "a number with more than 300 digits"
    return repr(v)


def validate_settings(settings: Mapping[str, Any], where: str = "settings",
                      fill_defaults: bool = True) -> dict[str, Any]:
    """Check a settings mapping against settings_schema() and return a clean dict (ints as int, floats as
    float); with fill_defaults every setting is present afterwards, at its default where not given.
    Raises ValueError naming `where`, the setting, its value and its range, before anything is computed.
    """
    if not isinstance(settings, Mapping):
        raise ValueError(f"{where}: 'settings' must be an object of name: value, got {type(settings).__name__}")
    rows = _rows()
    out: dict[str, Any] = {}
    for key, value in settings.items():
        row = rows.get(key)
        if row is None:
            raise ValueError(f"{where}: unknown setting {key!r}; valid settings are: {', '.join(rows)}")
        if row["kind"] == "choice":
            if value not in row["choices"]:
                raise ValueError(f"{where}: setting '{key}' is {value!r} but must be {row['range']}")
            out[key] = value
            continue
        v = _check_value(key, value, row["kind"], where)
        if not row["min"] <= v <= row["max"]:
            raise ValueError(f"{where}: setting '{key}' is {short_number(v)} but must be on {row['range']}")
        out[key] = v
    if fill_defaults:
        out = {key: out.get(key, row["default"]) for key, row in rows.items()}
    return out


def settings_table_markdown() -> str:
    """The settings table of SCENE_FORMAT.md, made from settings_schema() (a test keeps the file equal)."""
    lines = ["| key | default | valid | meaning |", "| --- | --- | --- | --- |"]
    for row in settings_schema():
        default = f'`"{row["default"]}"`' if row["kind"] == "choice" else f"{row['default']:g}"
        valid = row["range"] if row["kind"] != "choice" else ", ".join(f'`"{c}"`' for c in row["choices"])
        if row["kind"] == "int":
            valid = "int on " + valid
        lines.append(f"| `{row['name']}` | {default} | {valid} | {row['doc']} |")
    return "\n".join(lines)


def buildup_settings(settings: Mapping[str, Any]):
    """A snowbuild.BuildupSettings with every buildup field of `settings` set (scene-only keys skipped)."""
    s = _core.BuildupSettings()
    names = set(buildup_setting_names())
    for key, value in settings.items():
        if key in names:
            try:
                setattr(s, key, value)
            except (TypeError, ValueError) as e:
                raise ValueError(f"setting '{key}' = {value!r} is not accepted: {e}") from None
    return s


# ---- objects --------------------------------------------------------------------------------------

_PRIMITIVES = ("plane", "box", "sphere")
_ROLE_KEYS = ("role", "stick_weights")
_OBJECT_KEYS = {
    None: ("name", "mesh", "primitive", "matrix") + _ROLE_KEYS,
    "plane": ("name", "primitive", "size", "matrix") + _ROLE_KEYS,
    "box": ("name", "primitive", "size", "matrix") + _ROLE_KEYS,
    "sphere": ("name", "primitive", "radius", "segments", "matrix") + _ROLE_KEYS,
}
# What an object does in the bake: "receive" holds snow (and blocks it and the wind), "block" blocks snow
# and wind but holds none (a canopy, a fence: snow landing on it slides off), "ignore" is left out.
ROLES = ("receive", "block", "ignore")
DEFAULT_ROLE = "receive"
# A face holds snow when each of its corners has at least this stick weight (as for a vertex group).
STICK_WEIGHT_THRESHOLD = 0.5


def face_sticks(weights: np.ndarray, triangles: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Per face (triangles, then quads) whether snow may stick there: every corner's weight is at least
    STICK_WEIGHT_THRESHOLD (the rule the add-on's vertex-group mask uses too)."""
    held = np.asarray(weights, dtype=np.float64) >= STICK_WEIGHT_THRESHOLD
    parts = [held[np.asarray(f, dtype=np.int64)].all(axis=1) for f in (triangles, quads) if len(f)]
    return np.concatenate(parts) if parts else np.zeros(0, bool)


# The scene file's primitives, public so that other scene builders (the benchmarks, scripts) make the
# very same meshes. Each returns (vertices (n, 3) float, triangles (m, 3) int64, quads (k, 4) int64), in
# metres, centred on the origin, faces wound outwards (the plane's upwards).

def plane_mesh(sx: float, sy: float):
    """An open @sx x @sy square in the XY plane at z = 0 (one quad): the "plane" primitive."""
    hx, hy = sx / 2, sy / 2
    v = np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [hx, hy, 0.0], [-hx, hy, 0.0]])
    return v, np.zeros((0, 3), np.int64), np.array([[0, 1, 2, 3]], np.int64)


def box_mesh(sx: float, sy: float, sz: float):
    """A closed @sx x @sy x @sz box (eight vertices, six quads): the "box" primitive."""
    h = np.array([sx, sy, sz]) / 2
    v = np.array([[h[0] if i & 1 else -h[0], h[1] if i & 2 else -h[1], h[2] if i & 4 else -h[2]]
                  for i in range(8)])
    q = np.array([[0, 2, 3, 1], [0, 1, 5, 4], [0, 4, 6, 2], [1, 3, 7, 5], [2, 6, 7, 3], [4, 5, 7, 6]], np.int64)
    return v, np.zeros((0, 3), np.int64), q


def sphere_mesh(radius: float, segments: int):
    """A closed UV sphere of @radius, @segments around and half as many rings (triangle fans at the
    poles, quads between): the "sphere" primitive."""
    rings = max(2, segments // 2)
    theta = np.pi * np.arange(1, rings) / rings
    phi = 2 * np.pi * np.arange(segments) / segments
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring_pts = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.vstack([[0, 0, 1], ring_pts, [0, 0, -1]]) * radius
    south = len(v) - 1

    def ring(r, s):
        return 1 + (r - 1) * segments + s % segments

    s = np.arange(segments)
    tris = np.vstack([np.stack([np.zeros_like(s), ring(1, s), ring(1, s + 1)], -1),
                      np.stack([np.full_like(s, south), ring(rings - 1, s + 1), ring(rings - 1, s)], -1)])
    r, s2 = np.meshgrid(np.arange(1, rings - 1), s, indexing="ij")
    quads = np.stack([ring(r, s2), ring(r + 1, s2), ring(r + 1, s2 + 1), ring(r, s2 + 1)], -1).reshape(-1, 4)
    return v, tris.astype(np.int64), quads.astype(np.int64)


def _positive(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{where}: '{key}' must be a positive finite number (metres), got {value!r}")
    return float(value)


def _sizes(where: str, value: Any, n: int) -> tuple[float, ...]:
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ValueError(f"{where}: 'size' must be one number or a list of {n}, got {len(value)} values")
        return tuple(_positive(where, "size", x) for x in value)
    return (_positive(where, "size", value),) * n


def _matrix(where: str, value: Any) -> np.ndarray:
    if value is None:
        return np.eye(4)
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: 'matrix' must be 4 rows of 4 numbers (row-major), got {value!r}") from None
    if m.shape != (4, 4):
        raise ValueError(f"{where}: 'matrix' must be 4 rows of 4 numbers (row-major), got shape "
                         f"{tuple(m.shape)}")
    if not np.isfinite(m).all():
        raise ValueError(f"{where}: 'matrix' has a NaN or infinite entry")
    if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-12):
        raise ValueError(f"{where}: 'matrix' must be affine: its last row must be [0, 0, 0, 1] (translation goes "
                         f"in the last column), got {m[3].tolist()}")
    if np.abs(m).max() > MAX_COORDINATE:
        raise ValueError(f"{where}: 'matrix' has an entry of {np.abs(m).max():.3g}, beyond the {MAX_COORDINATE:g} "
                         f"the engine can place (metres); scale and move the object by less")
    det = float(np.linalg.det(m[:3, :3]))
    scale = float(np.abs(m[:3, :3]).max())
    if scale == 0.0 or abs(det) <= 1e-12 * scale**3:
        raise ValueError(f"{where}: 'matrix' is singular (it flattens the object); give each axis a non-zero scale")
    return m


@dataclass
class SceneObject:
    """One object of a scene, in its own coordinates plus the object-to-world matrix."""

    name: str
    vertices: np.ndarray  # float64 (N, 3), object space
    triangles: np.ndarray  # int64 (M, 3)
    quads: np.ndarray  # int64 (K, 4)
    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    source: str = ""  # the mesh file, or "primitive:NAME"
    role: str = DEFAULT_ROLE  # one of ROLES
    stick_weights: np.ndarray | None = None  # float (N,) per vertex, or None: snow may stick on every face

    def sticks(self) -> np.ndarray | None:
        """Per face (triangles, then quads) whether snow may stick: all False for a block object, the
        stick weights' faces for a masked one; None when it may stick everywhere."""
        n = len(self.triangles) + len(self.quads)
        if self.role == "block":
            return np.zeros(n, bool)
        if self.stick_weights is None:
            return None
        held = face_sticks(self.stick_weights, self.triangles, self.quads)
        return None if held.all() else held

    def world_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vertices, triangles, quads) with the matrix applied; faces reversed if the matrix mirrors."""
        m = self.matrix
        v = self.vertices @ m[:3, :3].T + m[:3, 3]
        t, q = self.triangles, self.quads
        if np.linalg.det(m[:3, :3]) < 0:  # a mirror turns the faces inside out: keep them outward
            t, q = t[:, ::-1].copy(), q[:, ::-1].copy()
        return v, t, q

    def mesh(self):
        v, t, q = self.world_arrays()
        reach = float(np.abs(v).max()) if len(v) else 0.0
        if not np.isfinite(reach) or reach > MAX_COORDINATE:
            raise ValueError(f"object '{self.name}': its matrix puts vertices {reach:.3g} m from the origin, beyond "
                             f"the {MAX_COORDINATE:g} m the engine can place; bring it nearer the origin")
        return _core.Mesh(self.name, v, t if len(t) else None, q if len(q) else None, self.sticks())


# Vertices are compared on a grid of this many metres: an object moved and moved back reads a few float32
# ulps off (0.89999992 against 0.89999998), which must not make its cache "of another scene"; 0.01 mm is
# far below any voxel the settings allow (0.1 mm and up).
GEOMETRY_TOLERANCE = 1e-5
_DIGEST_PREFIX = "objects:"


def geometry_digest(items: Iterable[tuple]) -> str:
    """The digest of world-space (name, vertices, triangles, quads[, role, sticks]), to tell whether a cache
    is of this scene: one SHA-256 per object (vertices to GEOMETRY_TOLERANCE), so a mismatch can name the
    object. ``role`` is one of ROLES (default "receive"; an "ignore" object needs no arrays) and ``sticks``
    the per-face flags of Mesh (None: everywhere). An object that receives snow everywhere digests as it
    did before roles existed, so older caches stay resumable."""
    per_object = []
    for item in items:
        name, v, t, q = item[:4]
        role = item[4] if len(item) > 4 and item[4] else DEFAULT_ROLE
        sticks = item[5] if len(item) > 5 else None
        if role == "ignore":
            per_object.append([name, "", role])
            continue
        h = hashlib.sha256()
        vertices = np.round(np.asarray(v, dtype=np.float64) / GEOMETRY_TOLERANCE).astype(np.int64)
        for a in (vertices, t, q):
            arr = np.ascontiguousarray(np.asarray(a if a is not None else np.zeros((0, 3)), dtype="<i8"))
            h.update(str(arr.shape).encode() + arr.tobytes())
        entry = [name, h.hexdigest()[:32]]
        held = None if sticks is None else np.asarray(sticks, dtype=bool)
        if role == "block":
            entry.append(role)
        elif held is not None and not held.all():
            entry += [role, hashlib.sha256(np.packbits(held).tobytes() + str(len(held)).encode()).hexdigest()[:32]]
        per_object.append(entry)
    return _DIGEST_PREFIX + json.dumps(per_object, ensure_ascii=True, separators=(",", ":"))


def _digest_role(entry: Any) -> str:
    return entry[2] if isinstance(entry, list) and len(entry) > 2 else DEFAULT_ROLE


def geometry_differences(cached: str, now: str) -> str:
    """Which objects differ between two geometry digests, for a message ("" when it cannot say)."""
    if not (isinstance(cached, str) and cached.startswith(_DIGEST_PREFIX) and now.startswith(_DIGEST_PREFIX)):
        return ""
    try:
        a = {e[0]: e for e in json.loads(cached[len(_DIGEST_PREFIX):])}
        b = {e[0]: e for e in json.loads(now[len(_DIGEST_PREFIX):])}
    except (ValueError, TypeError, IndexError, KeyError):
        return ""
    parts = []
    for n in b:
        if n not in a or a[n] == b[n]:
            continue
        was, role = _digest_role(a[n]), _digest_role(b[n])
        if was != role:
            parts.append(f"'{n}' changed role ({was} in the cache, {role} now)")
        elif a[n][1] != b[n][1]:
            parts.append(f"'{n}' moved or changed shape")
        else:
            parts.append(f"'{n}' holds snow on other faces (its face mask changed)")
    parts += [f"'{n}' is not in the cache" for n in b if n not in a]
    parts += [f"'{n}' is missing" for n in a if n not in b]
    return "; ".join(parts) or "the objects are in another order"


@dataclass
class Scene:
    """A validated scene: objects plus a full settings dict (see the module docstring)."""

    objects: list[SceneObject]
    settings: dict[str, Any]
    path: str | None = None

    def baked_objects(self) -> list[SceneObject]:
        """The objects the bake scan-converts: all but those whose role is "ignore", in file order."""
        return [o for o in self.objects if o.role != "ignore"]

    def meshes(self) -> list:
        """The baked objects (baked_objects()) as world-space snowbuild.Mesh values, in file order."""
        return [o.mesh() for o in self.baked_objects()]

    def digest(self) -> str:
        return geometry_digest((o.name, None, None, None, o.role, None) if o.role == "ignore" else
                               (o.name, *o.world_arrays(), o.role, o.sticks()) for o in self.objects)

    def buildup_settings(self):
        return buildup_settings(self.settings)

    def with_settings(self, overrides: Mapping[str, Any]) -> "Scene":
        """A copy with some settings replaced (validated as the file's are); None values are skipped."""
        merged = dict(self.settings)
        merged.update({k: v for k, v in overrides.items() if v is not None})
        where = "overrides" if self.path is None else f"{self.path} (with overrides)"
        return Scene(list(self.objects), validate_settings(merged, where), self.path)


def _load_object(index: int, obj: Any, base_dir: str, where_file: str, names: set[str]) -> SceneObject:
    if not isinstance(obj, Mapping):
        raise ValueError(f"{where_file}: objects[{index}] must be an object like "
                         f"{{\"name\": ..., \"mesh\": ...}}, got {obj!r}")
    name = obj.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"{where_file}: objects[{index}] needs a non-empty 'name' string")
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{where_file}: objects[{index}]'s name {name.encode('utf-8', 'replace').decode()!r} is "
                         f"not valid text (it holds a lone surrogate, an escape such as \\udc80); rename it") from None
    if len(name) > 256:
        raise ValueError(f"{where_file}: objects[{index}]'s name is {len(name)} characters long; keep it to 256")
    where = f"{where_file}: object '{name}'"
    if name in names:
        raise ValueError(f"{where}: the name is used twice; give each object its own name")
    names.add(name)
    has_mesh, has_prim = "mesh" in obj, "primitive" in obj
    if has_mesh == has_prim:
        raise ValueError(f"{where}: give exactly one of 'mesh' (a file) or 'primitive' "
                         f"({', '.join(_PRIMITIVES)})")
    prim = obj.get("primitive") if has_prim else None
    if has_prim and prim not in _PRIMITIVES:
        raise ValueError(f"{where}: unknown primitive {prim!r}; choose one of {', '.join(_PRIMITIVES)}")
    allowed = _OBJECT_KEYS[prim]
    for key in obj:
        if key not in allowed:
            raise ValueError(f"{where}: unknown key {key!r}; valid keys here are: {', '.join(allowed)}")
    matrix = _matrix(where, obj.get("matrix"))
    role = obj.get("role", DEFAULT_ROLE)
    if role not in ROLES:
        raise ValueError(f"{where}: 'role' is {role!r} but must be one of {', '.join(repr(r) for r in ROLES)} "
                         f"(receive: holds snow; block: blocks snow and wind but holds none; ignore: left out)")
    if "stick_weights" in obj and role != "receive":
        raise ValueError(f"{where}: 'stick_weights' limits where a receiving object holds snow, but its role is "
                         f"{role!r}; remove 'stick_weights' or make the role 'receive'")
    loaded = _load_geometry(obj, where, prim, has_mesh, matrix, base_dir, name)
    loaded.role = role
    if "stick_weights" in obj:
        loaded.stick_weights = _stick_weights(where, obj["stick_weights"], len(loaded.vertices))
    return loaded


def _stick_weights(where: str, value: Any, vertex_count: int) -> np.ndarray:
    """The per-vertex stick weights of an object, checked: one number on [0, 1] per vertex."""
    if not isinstance(value, list) or any(isinstance(w, bool) or not isinstance(w, (int, float)) for w in value):
        raise ValueError(f"{where}: 'stick_weights' must be a list of numbers, one per vertex "
                         f"(0: snow does not stick, 1: it does; a face holds snow when all its corners are "
                         f">= {STICK_WEIGHT_THRESHOLD:g})")
    if len(value) != vertex_count:
        raise ValueError(f"{where}: 'stick_weights' has {len(value)} values but the object has {vertex_count} "
                         f"vertices; give one weight per vertex, in the mesh's vertex order")
    weights = np.array(value, dtype=np.float64)
    bad = np.flatnonzero(~(np.isfinite(weights) & (weights >= 0.0) & (weights <= 1.0)))
    if len(bad):
        raise ValueError(f"{where}: 'stick_weights'[{int(bad[0])}] is {value[int(bad[0])]!r}; each weight must "
                         f"be on [0, 1]")
    return weights


def _load_geometry(obj: Mapping[str, Any], where: str, prim: Any, has_mesh: bool, matrix: np.ndarray,
                   base_dir: str, name: str) -> SceneObject:
    if has_mesh:
        rel = obj["mesh"]
        if not isinstance(rel, str) or not rel:
            raise ValueError(f"{where}: 'mesh' must be a file path string, got {rel!r}")
        path = rel if os.path.isabs(rel) else os.path.join(base_dir, rel)
        path = os.path.normpath(path)
        if not os.path.exists(path):
            raise ValueError(f"{where}: mesh file {path!r} does not exist; fix the path ('mesh' paths are "
                             f"relative to the scene file's folder)")
        if not os.path.isfile(path):
            raise ValueError(f"{where}: mesh file {path!r} is not a regular file (a directory, a device or a "
                             f"pipe); give the path of an .obj, .ply or .off file")
        try:
            v, t, q = meshio.read_mesh(path)
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None
        except OSError as e:
            raise ValueError(f"{where}: cannot read mesh file {path!r}: {e.strerror or e}") from None
        return SceneObject(name, v, t, q, matrix, path)
    if prim == "plane":
        sx, sy = _sizes(where, obj.get("size", 2.0), 2)
        v, t, q = plane_mesh(sx, sy)
    elif prim == "box":
        sx, sy, sz = _sizes(where, obj.get("size", 1.0), 3)
        v, t, q = box_mesh(sx, sy, sz)
    else:
        r = _positive(where, "radius", obj.get("radius", 1.0))
        seg = obj.get("segments", 48)
        if isinstance(seg, bool) or not isinstance(seg, int) or not 8 <= seg <= 4096:
            raise ValueError(f"{where}: 'segments' must be a whole number on [8, 4096], got {seg!r}")
        v, t, q = sphere_mesh(r, seg)
    return SceneObject(name, v, t, q, matrix, f"primitive:{prim}")


def scene_from_dict(data: Any, base_dir: str = ".", path: str | None = None) -> Scene:
    """Validate a parsed scene (the JSON's top-level object); mesh paths are relative to base_dir."""
    where = path or "scene"
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: the scene must be a JSON object with 'objects' and 'settings'")
    for key in data:
        if key not in ("objects", "settings", "comment"):
            raise ValueError(f"{where}: unknown top-level key {key!r}; valid keys are: objects, settings, comment")
    objs = data.get("objects")
    if not isinstance(objs, list) or not objs:
        raise ValueError(f"{where}: 'objects' must be a non-empty list of objects to put snow on")
    names: set[str] = set()
    objects = [_load_object(i, o, base_dir, where, names) for i, o in enumerate(objs)]
    if all(o.role == "ignore" for o in objects):
        raise ValueError(f"{where}: every object's role is 'ignore', so snow has nothing to fall on; give at "
                         f"least one object the role 'receive' (or 'block')")
    settings = validate_settings(copy.deepcopy(data.get("settings", {})), f"{where}: settings")
    return Scene(objects, settings, path)


class _DuplicateKey(ValueError):
    pass


def _refuse_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """JSON allows a key twice and the last would win silently: a scene file that does it is refused."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key[:80])
        out[key] = value
    return out


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a scene file (JSON); raises ValueError (bad contents) or OSError (unreadable)."""
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isfile(path):
        raise ValueError(f"scene file {path!r} is not a regular file (a directory, a device or a pipe)")
    if os.path.isfile(path) and os.path.getsize(path) > MAX_SCENE_FILE_BYTES:
        raise ValueError(f"scene file {path!r} is {os.path.getsize(path) / 2**20:.0f} MiB; a scene file lists "
                         f"objects and settings (meshes go in their own files), at most "
                         f"{MAX_SCENE_FILE_BYTES // 2**20} MiB")
    try:
        with open(path, "rb") as f:
            text = f.read().decode("utf-8")
    except FileNotFoundError:
        raise ValueError(f"scene file {path!r} does not exist") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text (UTF-8) file: {e}") from None
    try:
        data = json.loads(text, object_pairs_hook=_refuse_duplicate_keys)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}:{e.lineno}:{e.colno}: not valid JSON: {e.msg}") from None
    except _DuplicateKey as e:
        raise ValueError(f"{path}: the key {str(e)!r} is given twice in one object; keep one") from None
    return scene_from_dict(data, os.path.dirname(os.path.abspath(path)), path)
