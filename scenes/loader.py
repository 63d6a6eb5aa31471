"""Load a TOML scene file into :class:`crystalbox.scenes.model.Scene`.

Three stages, each raising :class:`crystalbox.errors.UserError` that names the file, the
line (TOML syntax errors always; other errors where the field's line can be found in
the text), the field (dotted path such as ``crystals[0].shape.edges_mm``) and what was
expected:

1. TOML syntax (:mod:`tomllib`);
2. the JSON Schema (:mod:`crystalbox.scenes.schema`): unknown or missing fields,
   types, ranges, enumerations;
3. meaning: materials exist, files exist inside the scene folder, solids are convex and
   bounded, rotations orthonormal, the pinhole camera's M/N equals sw/sh, and so on.

Files a scene names (meshes, images) are resolved against the scene file's folder.
Absolute paths, ``..`` components and symbolic links that lead outside that folder are
refused; ``data:<path>`` names a file under crystalbox's bundled ``data/`` folder.
Scene files never execute code: TOML is data, and nothing in a scene is evaluated.
"""
from __future__ import annotations

import hashlib
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import look_at
from ..errors import UserError
from ..paths import data_dir
from .. import optics as media_mod
from . import geometry as geo
from . import model as M
from . import schema as S
from .texture import layout_from_dict

DEFAULT_SPP = 64
DEFAULT_DEPTH = 15


# ----------------------------------------------------------------------------- helpers

def _fmt_path(path) -> str:
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


class _Lines:
    """Best-effort map from a field path to the line that defines it in TOML text.

    Handles ``[table]`` and ``[[array]]`` headers, dotted and quoted keys, and inline
    tables (a field inside an inline table maps to the line of the enclosing key).
    """

    _key = r'(?:[A-Za-z0-9_-]+|"[^"]*"|\'[^\']*\')'

    def __init__(self, text: str):
        self.map: dict[tuple, int] = {}
        counters: dict[tuple, int] = {}
        table: tuple = ()
        hdr = re.compile(r"^\s*(\[\[?)\s*(" + self._key + r"(?:\s*\.\s*" + self._key
                         + r")*)\s*\]\]?")
        kv = re.compile(r"^\s*(" + self._key + r"(?:\s*\.\s*" + self._key + r")*)\s*=")
        depth = 0  # bracket depth of multi-line arrays: keys inside are not keys
        for lineno, line in enumerate(text.splitlines(), start=1):
            stripped = line.split("#", 1)[0] if '"' not in line else line
            if depth == 0:
                m = hdr.match(line)
                if m:
                    keys = self._split(m.group(2))
                    resolved = self._resolve(keys, counters, array=m.group(1) == "[[")
                    table = resolved
                    self.map.setdefault(table, lineno)
                    continue
                m = kv.match(line)
                if m:
                    keys = tuple(self._split(m.group(1)))
                    self.map.setdefault(table + keys, lineno)
            depth += stripped.count("[") - stripped.count("]")
            depth = max(depth, 0)

    @staticmethod
    def _split(s: str) -> list[str]:
        parts = re.findall(r'"[^"]*"|\'[^\']*\'|[A-Za-z0-9_-]+', s)
        return [p[1:-1] if p[0] in "\"'" else p for p in parts]

    def _resolve(self, keys, counters, array: bool) -> tuple:
        # walk the header's keys, inserting the current index of every array of tables
        out: tuple = ()
        for k, key in enumerate(keys):
            out = out + (key,)
            last = k == len(keys) - 1
            if last and array:
                n = counters.get(out, -1) + 1
                counters[out] = n
                out = out + (n,)
            elif out in counters:
                out = out + (counters[out],)
        return out

    def find(self, path) -> int | None:
        path = tuple(path)
        for n in range(len(path), -1, -1):
            if path[:n] in self.map:
                return self.map[path[:n]]
        return None


class _Ctx:
    """What every check needs to build a good message."""

    def __init__(self, file: Path, text: str):
        self.file = file
        self.lines = _Lines(text)
        self.base = file.parent.resolve()

    def error(self, path, message: str) -> UserError:
        return UserError(message, file=str(self.file), field=_fmt_path(path) or None,
                         line=self.lines.find(path))

    def resolve_path(self, value: str, path) -> Path:
        """A file named by the scene, resolved safely (see module doc)."""
        if not isinstance(value, str) or not value:
            raise self.error(path, f"expected a file path (string), got {value!r}")
        if value.startswith("data:"):
            base, rel = data_dir().resolve(), value[5:]
            where = "crystalbox's data folder"
        else:
            base, rel = self.base, value
            where = f"the scene's folder {self.base}"
        p = Path(rel)
        if p.is_absolute() or re.match(r"^[A-Za-z]:[\\/]", rel):
            raise self.error(path, f"absolute paths are not allowed ({value!r}); give a path "
                                   f"relative to {where}, or data:<path> for bundled data")
        if ".." in p.parts:
            raise self.error(path, f"'..' is not allowed in {value!r}: files must lie inside "
                                   f"{where} (or use data:<path>)")
        full = (base / p).resolve()
        if full != base and base not in full.parents:
            raise self.error(path, f"{value!r} leads outside {where} (through a symbolic "
                                   "link); copy the file next to the scene")
        if not full.is_file():
            raise self.error(path, f"file not found: {full}")
        return full


def _unit(ctx, v, path) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n < 1e-12:
        raise ctx.error(path, f"expected a non-zero direction, got {list(v)}")
    return a / n


def _rotation_from_steps(ctx, steps, path) -> np.ndarray:
    R = np.eye(3)
    for i, step in enumerate(steps):
        axis = _unit(ctx, step["axis"], path + [i, "axis"])
        R = media_mod.rotation_matrix(axis, float(step["angle_deg"])) @ R
    return R


def _rotation_matrix(ctx, mat, path) -> np.ndarray:
    A = np.asarray(mat, dtype=float)
    err = float(np.max(np.abs(A @ A.T - np.eye(3))))
    if err > 1e-6:
        raise ctx.error(path, f"not a rotation matrix: rows are not orthonormal (max "
                              f"|R R^T - I| = {err:.2g}, expected <= 1e-6)")
    if np.linalg.det(A) < 0:
        raise ctx.error(path, "not a rotation matrix: determinant is -1 (a reflection)")
    return A


def _pose(ctx, d, path) -> M.Pose:
    R = _rotation_from_steps(ctx, d.get("rotate", []), path + ["rotate"])
    t = np.asarray(d.get("position_mm", [0.0, 0.0, 0.0]), dtype=float)
    return M.Pose(R, t)


# ----------------------------------------------------------------------------- schema stage

_UNIT_RE = re.compile(r"^\s*[-+0-9.eE]+\s*([A-Za-zµ°]+)\s*$")


def _describe(schema: dict) -> str:
    return schema.get("description", "") if isinstance(schema, dict) else ""


def _schema_error(ctx: _Ctx, err, prefix=()) -> UserError:
    """Turn one jsonschema ValidationError into a UserError for people."""
    path = list(prefix) + list(err.absolute_path)
    v = err.validator
    inst = err.instance
    sch = err.schema
    desc = _describe(sch)
    if v == "additionalProperties":
        props = sorted(sch.get("properties", {}))
        extra = sorted(set(inst) - set(props))
        key = extra[0]
        hint = ""
        for suffix, unit in (("_mm", "millimetres"), ("_deg", "degrees"), ("_nm", "nanometres")):
            if key + suffix in props:
                hint = f" (units are part of the name: write {key + suffix}, in {unit})"
        for p in props:
            if not hint and "_" in key and p.endswith(("_mm", "_deg", "_nm")) \
                    and key.rsplit("_", 1)[0] == p.rsplit("_", 1)[0] and key != p:
                hint = f" (this field is {p}; convert the value to {p.rsplit('_', 1)[1]})"
        return ctx.error(path + [key], f"unknown field '{key}'{hint}; expected one of: "
                                       f"{', '.join(props)}")
    if v == "required":
        missing = [k for k in err.validator_value if k not in inst][0]
        sub = _describe(sch.get("properties", {}).get(missing, {}))
        return ctx.error(path + [missing], "missing required field" + (f" ({sub})" if sub else ""))
    if v == "type":
        hint = ""
        if isinstance(inst, str) and _UNIT_RE.match(inst):
            hint = "; write a plain number in the unit the field names (mm, nm or deg)"
        want = err.validator_value
        want = " or ".join(want) if isinstance(want, list) else want
        return ctx.error(path, f"expected {want}" + (f" ({desc})" if desc else "")
                         + f", got {inst!r}{hint}")
    if v in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
        op = {"minimum": ">=", "exclusiveMinimum": ">", "maximum": "<=",
              "exclusiveMaximum": "<"}[v]
        return ctx.error(path, f"expected a value {op} {err.validator_value}"
                         + (f" ({desc})" if desc else "") + f", got {inst!r}")
    if v in ("enum", "const"):
        allowed = err.validator_value if v == "enum" else [err.validator_value]
        return ctx.error(path, f"expected one of {', '.join(map(repr, allowed))}, got {inst!r}")
    if v in ("minItems", "maxItems"):
        n = len(inst)
        lo, hi = sch.get("minItems"), sch.get("maxItems")
        want = f"{lo}" if lo == hi else (f"at least {lo}" if v == "minItems" else f"at most {hi}")
        return ctx.error(path, f"expected {want} items" + (f" ({desc})" if desc else "")
                         + f", got {n}")
    if v in ("anyOf", "oneOf"):
        # pick the branch that matched the instance's type/keys best and report its error
        best = None
        for sub in err.context or []:
            if sub.validator in ("type", "enum", "const") and not sub.relative_path:
                continue
            if best is None or len(sub.absolute_path) > len(best.absolute_path):
                best = sub
        if best is not None:
            return _schema_error(ctx, best, prefix)
        return ctx.error(path, f"expected {desc or 'a different value'}, got {inst!r}")
    return ctx.error(path, f"{err.message}" + (f" ({desc})" if desc else ""))


def _validate(ctx: _Ctx, instance, schema, prefix=()) -> None:
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema)
    errors = list(validator.iter_errors(instance))
    if not errors:
        return
    # report the first error in document order (by line), deepest first on ties
    # (an unknown field first: a misspelt name also makes the right one "missing")
    def key(e):
        line = ctx.lines.find(list(prefix) + list(e.absolute_path)) or 0
        return (e.validator != "additionalProperties", line, -len(e.absolute_path))
    raise _schema_error(ctx, sorted(errors, key=key)[0], prefix)


# ----------------------------------------------------------------------------- materials

def _material(ctx: _Ctx, spec, path) -> media_mod.Material:
    if isinstance(spec, str):
        try:
            return media_mod.load_material(spec)
        except UserError as exc:
            raise ctx.error(path, exc.detail) from None
    try:
        return media_mod.material_from_dict(spec, where=str(ctx.file))
    except UserError as exc:
        sub = (exc.field or "").split(".") if exc.field else []
        raise ctx.error(list(path) + sub, exc.detail) from None


def _principal_axes(ctx: _Ctx, material, d: dict | None, path, c_axis=None) -> np.ndarray:
    """Crystal axes (rows) in the object's local frame from an orientation table."""
    if not d:
        return np.eye(3)
    keys = [k for k in ("optic_axis", "principal_axes", "rotation", "binormal") if k in d]
    if len(keys) > 1:
        raise ctx.error(path + [keys[1]], f"give only one of optic_axis, principal_axes, "
                                          f"rotation, binormal (got {', '.join(keys)})")
    if not keys:
        return np.eye(3)
    k = keys[0]
    if k == "optic_axis":
        if material.kind == "biaxial":
            raise ctx.error(path + [k], f"'{material.name}' is biaxial: it has two optic axes; "
                                        "orient it by principal_axes, rotation or binormal")
        v = d[k]
        if isinstance(v, str):
            if c_axis is None:
                raise ctx.error(path + [k], "\"c\" (the trigonal axis) needs shape.kind = "
                                            "\"rhombohedron\"; give a direction instead")
            axis = c_axis
        else:
            axis = _unit(ctx, v, path + [k])
        ref = d.get("reference")
        if ref is not None:
            ref = _unit(ctx, ref, path + ["reference"])
            if abs(float(ref @ axis)) > 0.999:
                raise ctx.error(path + ["reference"], "must not be parallel to the optic axis")
        return media_mod.axes_from_optic_axis(axis, ref)
    if k == "principal_axes":
        A = np.asarray(d[k], dtype=float)
        try:
            rows = np.array([_unit(ctx, a, path + [k, i]) for i, a in enumerate(A)])
        except UserError:
            raise
        err = float(np.max(np.abs(rows @ rows.T - np.eye(3))))
        if err > 1e-6:
            raise ctx.error(path + [k], f"axes must be orthogonal (max |A A^T - I| = {err:.2g})")
        if np.linalg.det(rows) < 0:
            raise ctx.error(path + [k], "axes must be right-handed (z = x cross y)")
        return media_mod.orthonormalize_axes(rows)
    if k == "rotation":
        rot = d[k]
        if rot and isinstance(rot[0], dict):
            R = _rotation_from_steps(ctx, rot, path + [k])
        else:
            R = _rotation_matrix(ctx, rot, path + [k])
        return R.T  # rows: images of the local x, y, z axes
    # binormal
    if material.kind != "biaxial":
        raise ctx.error(path + [k], f"binormal orientation needs a biaxial material, "
                                    f"'{material.name}' is {material.kind}")
    b1 = _unit(ctx, d[k], path + [k])
    p = np.asarray(d.get("axial_plane", [1.0, 0.0, 0.0]), dtype=float)
    p = p - (p @ b1) * b1
    if np.linalg.norm(p) < 1e-9:
        raise ctx.error(path + ["axial_plane"], "must not be parallel to the binormal")
    p = p / np.linalg.norm(p)
    wl = float(d.get("reference_nm", 589.3))
    na, nb, ng = (float(x) for x in material.principal_indices(wl))
    V = media_mod.binormal_half_angle(na, nb, ng)
    # crystal frame: b1 = cos V z + sin V x, b2 = cos V z - sin V x; the in-plane
    # direction q = cos V x - sin V z is orthogonal to b1 with b2 . q < 0, so q = -p
    q = -p
    x = math.cos(V) * q + math.sin(V) * b1
    z = -math.sin(V) * q + math.cos(V) * b1
    y = np.cross(z, x)
    return np.array([x, y, z])


# ----------------------------------------------------------------------------- objects

def _shape(ctx: _Ctx, d: dict, path) -> tuple[str, Any, np.ndarray | None, Path | None]:
    kind = d["kind"]
    allowed = {"planes": {"kind", "planes"}, "vertices": {"kind", "vertices_mm", "face_names"},
               "rhombohedron": {"kind", "edges_mm", "obtuse_deg"},
               "mesh": {"kind", "file", "scale"}}[kind]
    extra = sorted(set(d) - allowed)
    if extra:
        raise ctx.error(path + [extra[0]], f"not used by shape kind '{kind}'; expected: "
                                           f"{', '.join(sorted(allowed))}")
    try:
        if kind == "planes":
            if "planes" not in d:
                raise ctx.error(path + ["planes"], "missing: a list of {normal, offset_mm}")
            pl = d["planes"]
            names = [p.get("name", f"face-{i}") for i, p in enumerate(pl)]
            if len(set(names)) != len(names):
                raise ctx.error(path + ["planes"], "face names must be unique")
            poly = geo.polyhedron_from_planes([p["normal"] for p in pl],
                                              [p["offset_mm"] for p in pl], names)
            return kind, poly, None, None
        if kind == "vertices":
            if "vertices_mm" not in d:
                raise ctx.error(path + ["vertices_mm"], "missing: a list of [x, y, z] in mm")
            poly = geo.polyhedron_from_vertices(d["vertices_mm"], d.get("face_names"))
            return kind, poly, None, None
        if kind == "rhombohedron":
            if "edges_mm" not in d:
                raise ctx.error(path + ["edges_mm"], "missing: the three edge lengths in mm")
            poly, c = geo.rhombohedron(d["edges_mm"], d.get("obtuse_deg", geo.CALCITE_OBTUSE_DEG))
            return kind, poly, c, None
        if "file" not in d:
            raise ctx.error(path + ["file"], "missing: a PLY or OBJ file")
        f = ctx.resolve_path(d["file"], path + ["file"])
        try:
            mesh = geo.load_mesh(f)
        except OSError as exc:
            raise ctx.error(path + ["file"], f"cannot read {f}: {exc}") from None
        s = float(d.get("scale", 1.0))
        mesh = geo.TriangleMesh(mesh.vertices * s, mesh.triangles, mesh.face_id, mesh.face_names)
        return kind, mesh, None, f
    except geo.GeometryError as exc:
        field = {"planes": "planes", "vertices": "vertices_mm", "rhombohedron": "edges_mm",
                 "mesh": "file"}[kind]
        raise ctx.error(path + [field], str(exc)) from None


def _crystal(ctx, d, path) -> M.Crystal:
    mat = _material(ctx, d["material"], path + ["material"])
    kind, local, c_axis, src = _shape(ctx, d["shape"], path + ["shape"])
    axes_local = _principal_axes(ctx, mat, d.get("orientation"), path + ["orientation"], c_axis)
    pose = _pose(ctx, d, path)
    world = local.transformed(pose.rotation, pose.translation)
    medium = media_mod.Medium(mat, axes_local @ pose.rotation.T)
    return M.Crystal(d["name"], mat, medium, kind, world, local, pose, src)


def _plate(ctx, d, path) -> M.Plate:
    pose = _pose(ctx, d, path)
    total = sum(float(layer["thickness_mm"]) for layer in d["layers"])
    layers, top = [], total
    for i, ld in enumerate(d["layers"]):
        lp = path + ["layers", i]
        mat = _material(ctx, ld["material"], lp + ["material"])
        axes_local = _principal_axes(ctx, mat, ld.get("orientation"), lp + ["orientation"])
        t = float(ld["thickness_mm"])
        layers.append(M.Layer(ld.get("name", f"layer-{i}"), mat,
                              media_mod.Medium(mat, axes_local @ pose.rotation.T), t,
                              (top - t, top)))
        top -= t
    return M.Plate(d["name"], tuple(layers), tuple(float(x) for x in d["size_mm"]), pose,
                   bool(d.get("coherent", False)), d.get("edges", "black"))


def _filter(ctx, d, path) -> M.Filter:
    w, dd = (float(x) for x in d["size_mm"])
    holes = []
    for i, h in enumerate(d.get("holes", [])):
        c = tuple(float(x) for x in h.get("center_mm", [0.0, 0.0]))
        r = float(h["radius_mm"])
        if abs(c[0]) + r > w / 2 or abs(c[1]) + r > dd / 2:
            raise ctx.error(path + ["holes", i], f"hole (centre {list(c)} mm, radius {r} mm) "
                                                 f"does not fit inside the {w} x {dd} mm sheet")
        for j, o in enumerate(holes):
            if math.hypot(c[0] - o.center_mm[0], c[1] - o.center_mm[1]) <= r + o.radius_mm:
                raise ctx.error(path + ["holes", i], f"hole overlaps hole {j}")
        holes.append(M.Hole(c, r))
    return M.Filter(d["name"], float(d["thickness_mm"]), (w, dd), tuple(holes), _pose(ctx, d, path))


def _lamp(ctx, d, path) -> M.Lamp:
    kind = d["kind"]
    need = {"point": ("position_mm",), "spot": ("position_mm", "direction",
                                                "cone_half_angle_deg"),
            "directional": ("direction",), "area": ("position_mm", "direction", "size_mm")}
    for k in need[kind]:
        if k not in d:
            raise ctx.error(path + [k], f"a {kind} lamp needs {k}")
    pol = d.get("polarization", "unpolarized")
    if pol != "unpolarized":
        m = re.fullmatch(r"linear:\s*([-+0-9.eE]+)", pol)
        if not m:
            raise ctx.error(path + ["polarization"], f"expected 'unpolarized' or "
                                                     f"'linear:<angle_deg>', got {pol!r}")
    direction = _unit(ctx, d["direction"], path + ["direction"]) if "direction" in d \
        else np.array([0.0, 0.0, -1.0])
    spec = d.get("spectrum", "E")
    spec = spec if isinstance(spec, str) else tuple(float(x) for x in spec)
    return M.Lamp(d["name"], kind, np.asarray(d.get("position_mm", [0, 0, 0]), dtype=float),
                  direction, float(d.get("cone_half_angle_deg", 90.0)),
                  tuple(float(x) for x in d.get("size_mm", (0.0, 0.0))), spec,
                  float(d.get("scale", 1.0)), pol)


def _camera_pose(ctx, d, path) -> M.CameraPose:
    keys = [k for k in ("look_at", "R") if k in d]
    if len(keys) != 1:
        raise ctx.error(path, "give either look_at = {origin_mm, target_mm, up} or R with t_mm")
    if "look_at" in d:
        la = d["look_at"]
        o = np.asarray(la["origin_mm"], dtype=float)
        target = np.asarray(la["target_mm"], float)
        _unit(ctx, target - o, path + ["look_at", "target_mm"])
        up = _unit(ctx, la.get("up", [0.0, 0.0, 1.0]), path + ["look_at", "up"])
        try:
            R = look_at(o, target, up)
        except UserError:
            raise ctx.error(path + ["look_at", "up"], "must not be parallel to the viewing "
                                                      "direction") from None
        return M.CameraPose(R, -R @ o)
    if "t_mm" not in d:
        raise ctx.error(path + ["t_mm"], "R needs t_mm (OpenCV translation, mm)")
    R = _rotation_matrix(ctx, d["R"], path + ["R"])
    return M.CameraPose(R, np.asarray(d["t_mm"], dtype=float))


def _camera(ctx, d, scene_screens, path) -> M.Camera:
    kind = d["kind"]
    _validate(ctx, d, S.CAMERA_KINDS[kind], prefix=path)
    W, H = (int(x) for x in d["resolution"])
    if kind == "pinhole":
        sw, sh, zn = float(d["sw_mm"]), float(d["sh_mm"]), float(d["zn_mm"])
        if abs((W / H) / (sw / sh) - 1) > 5e-3:
            raise ctx.error(path + ["resolution"], f"M/N = {W}/{H} = {W / H:.4f} must equal "
                                                   f"sw/sh = {sw / sh:.4f} (square pixels, "
                                                   "section 4.3.4), within 0.5%")
        return M.PinholeCamera("pinhole", W, H, sw, sh, zn, float(d.get("aperture_mm", 0.0)),
                               _camera_pose(ctx, d["pose"], path + ["pose"]))
    if kind == "thin_lens":
        f, s = float(d["focal_length_mm"]), float(d["focus_distance_mm"])
        if s <= f:
            raise ctx.error(path + ["focus_distance_mm"], f"must exceed the focal length "
                                                          f"({f} mm) to form a real image")
        return M.ThinLensCamera("thin_lens", W, H, f, tuple(float(x) for x in d["sensor_mm"]),
                                f / float(d["f_number"]), s,
                                _camera_pose(ctx, d["pose"], path + ["pose"]))
    if kind == "opencv":
        return M.OpenCVCamera("opencv", W, H, float(d["fx"]), float(d["fy"]), float(d["cx"]),
                              float(d["cy"]), tuple(float(x) for x in d.get("distortion", ())),
                              _camera_pose(ctx, d["pose"], path + ["pose"]))
    if kind == "conoscope":
        axis = _unit(ctx, d["axis"], path + ["axis"])
        up = np.asarray(d.get("up", [0.0, 1.0, 0.0]), dtype=float)
        up = up - (up @ axis) * axis
        if np.linalg.norm(up) < 1e-9:
            raise ctx.error(path + ["up"], "must not be parallel to axis")
        return M.ConoscopeCamera("conoscope", W, H, float(d["na"]),
                                 np.asarray(d["focus_mm"], dtype=float), axis,
                                 up / np.linalg.norm(up))
    if d["screen"] not in scene_screens:
        raise ctx.error(path + ["screen"], f"no [[screens]] entry named {d['screen']!r} "
                                           f"(screens: {', '.join(scene_screens) or 'none'})")
    return M.ScreenCamera("screen", W, H, d["screen"])


def _spectral(ctx, d, path) -> M.Spectral:
    if d is None:
        return M.Spectral("fixed", tuple(np.linspace(380.0, 780.0, 21)), (380.0, 780.0))
    rng = tuple(float(x) for x in d.get("range_nm", (380.0, 780.0)))
    if rng[1] <= rng[0]:
        raise ctx.error(path + ["range_nm"], f"expected [min, max] with min < max, got {list(rng)}")
    if d["mode"] == "continuous":
        for k in ("wavelengths_nm", "count"):
            if k in d:
                raise ctx.error(path + [k], "only for mode = \"fixed\"")
        return M.Spectral("continuous", (), rng)
    if ("wavelengths_nm" in d) == ("count" in d):
        raise ctx.error(path, "mode = \"fixed\" needs exactly one of wavelengths_nm or count")
    if "count" in d:
        n = int(d["count"])
        wl = tuple(np.linspace(rng[0], rng[1], n)) if n > 1 else ((rng[0] + rng[1]) / 2,)
    else:
        wl = tuple(float(x) for x in d["wavelengths_nm"])
    return M.Spectral("fixed", tuple(float(x) for x in wl), (min(wl), max(wl)))


def _box(ctx, d, path) -> M.Box:
    size = tuple(float(x) for x in d["size_mm"])
    medium = _material(ctx, d.get("medium", "vacuum"), path + ["medium"])
    if medium.anisotropic:
        raise ctx.error(path + ["medium"], "the box medium must be isotropic")
    geom = M.box_walls(size)
    walls = {}
    spec = d.get("walls", {})
    for name in M.WALL_NAMES:
        w = spec.get(name, "black")
        g = geom[name]
        if w == "black":
            walls[name] = M.Wall(name, "black", **g)
        elif "rgb" in w:
            walls[name] = M.Wall(name, "rgb", tuple(float(x) for x in w["rgb"]), None,
                                 float(w.get("scale", 1.0)), **g)
        elif "image" in w:
            img = ctx.resolve_path(w["image"], path + ["walls", name, "image"])
            walls[name] = M.Wall(name, "image", (0.0, 0.0, 0.0), img, float(w.get("scale", 1.0)),
                                 **g)
        else:
            walls[name] = M.Wall(name, "layout", tuple(float(x) for x in
                                                       w.get("background_rgb", (0.0, 0.0, 0.0))),
                                 None, float(w.get("scale", 1.0)), **g)
    t = d.get("wall_thickness_mm", 0.0)
    thickness = ({w: float(t) for w in M.SIDE_WALLS} if not isinstance(t, dict)
                 else {w: float(t.get(w, 0.0)) for w in M.SIDE_WALLS})
    return M.Box(size, medium, walls, thickness)


def _texture(ctx, d, box: M.Box | None, path) -> M.TexturePlacement:
    d = dict(d)
    placement = d.pop("placement", {})
    for key in ("image",):
        if isinstance(d.get(key), str):
            d[key] = str(ctx.resolve_path(d[key], path + [key]))
    if isinstance(d.get("colors"), str) and d["colors"].lower().endswith(
            (".png", ".exr", ".tif", ".tiff", ".jpg", ".jpeg")):
        d["colors"] = str(ctx.resolve_path(d["colors"], path + ["colors"]))
    try:
        layout = layout_from_dict(d, where=str(ctx.file), base_dir=ctx.base)
    except UserError as exc:
        raise ctx.error((exc.field or "texture").split("."), exc.detail) from None
    wall_name = placement.get("wall", "bottom")
    if box is None:
        raise ctx.error(path, "a [texture] needs a [box] to lie on")
    wall = box.walls[wall_name]
    if wall.kind != "layout":
        raise ctx.error(path + ["placement", "wall"],
                        f"box.walls.{wall_name} must be {{ layout = true }} to carry the texture "
                        f"(it is {wall.kind!r})")
    for other in box.walls.values():
        if other.kind == "layout" and other.name != wall_name:
            raise ctx.error(["box", "walls", other.name], f"layout = true, but the texture lies "
                                                          f"on the {wall_name} wall")
    s, t = placement.get("center_mm", [wall.size_mm[0] / 2, wall.size_mm[1] / 2])
    rot = math.radians(float(placement.get("rotation_deg", 0.0)))
    e_u = math.cos(rot) * wall.u_axis + math.sin(rot) * wall.v_axis
    e_v = -math.sin(rot) * wall.u_axis + math.cos(rot) * wall.v_axis
    center = wall.origin + s * wall.u_axis + t * wall.v_axis
    tp = M.TexturePlacement(layout, wall_name, center, float(placement.get("rotation_deg", 0.0)),
                            e_u, e_v)
    # the layout must fit on the wall
    corners = tp.outer_corners_world()
    su = (corners - wall.origin) @ wall.u_axis
    sv = (corners - wall.origin) @ wall.v_axis
    tol = 1e-6
    if su.min() < -tol or sv.min() < -tol or su.max() > wall.size_mm[0] + tol or \
            sv.max() > wall.size_mm[1] + tol:
        raise ctx.error(path + ["placement"], f"the {layout.width_mm:g} x {layout.height_mm:g} mm "
                                              f"layout does not fit on the {wall_name} wall "
                                              f"({wall.size_mm[0]:g} x {wall.size_mm[1]:g} mm) "
                                              "at this placement")
    return tp


# ----------------------------------------------------------------------------- entry points

def loads_scene(text: str, path: str | Path = "<string>") -> M.Scene:
    """Load a scene from TOML ``text``; ``path`` names it and anchors relative files."""
    file = Path(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line = int(m.group(1)) if m else None
        msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg)
        col = f", column {m.group(2)}" if m else ""
        raise UserError(f"invalid TOML: {msg}{col}", file=str(file), line=line) from None
    ctx = _Ctx(file, text)
    if str(doc.get("format", "")).startswith("crystalbox-numerical-tests/"):
        # the one other TOML format under data/scenes: say what it is rather than list its fields
        raise UserError("this is the numerical case set of `crystalbox verify` (format "
                        f"{doc['format']!r}), not a scene; the scenes are: "
                        f"{', '.join(bundled_scenes())}", file=str(file), field="format")
    _validate(ctx, doc, S.SCENE)

    box = _box(ctx, doc["box"], ["box"]) if "box" in doc else None
    if box is not None and any(w.kind == "layout" for w in box.walls.values()) \
            and "texture" not in doc:
        wall = next(w.name for w in box.walls.values() if w.kind == "layout")
        raise ctx.error(["box", "walls", wall, "layout"], "layout = true needs a [texture] table")
    texture = _texture(ctx, doc["texture"], box, ["texture"]) if "texture" in doc else None

    names: dict[str, list] = {}

    def unique(kind, items):
        for i, it in enumerate(items):
            if it["name"] in names:
                raise ctx.error([kind, i, "name"], f"name {it['name']!r} is already used by "
                                                   f"{_fmt_path(names[it['name']])}")
            names[it["name"]] = [kind, i]

    for k in ("crystals", "plates", "filters", "screens", "polarizers", "lamps"):
        unique(k, doc.get(k, []))
    crystals = tuple(_crystal(ctx, d, ["crystals", i]) for i, d in enumerate(doc.get("crystals", [])))
    plates = tuple(_plate(ctx, d, ["plates", i]) for i, d in enumerate(doc.get("plates", [])))
    filters = tuple(_filter(ctx, d, ["filters", i]) for i, d in enumerate(doc.get("filters", [])))
    screens = tuple(M.Screen(d["name"], tuple(float(x) for x in d["size_mm"]),
                             tuple(float(x) for x in d.get("reflectance", (0.8, 0.8, 0.8))),
                             _pose(ctx, d, ["screens", i]))
                    for i, d in enumerate(doc.get("screens", [])))
    polarizers = tuple(M.Polarizer(d["name"], d.get("role", "polarizer"), float(d["angle_deg"]),
                                   tuple(float(x) for x in d["size_mm"]),
                                   float(d.get("extinction", 0.0)), _pose(ctx, d, ["polarizers", i]))
                       for i, d in enumerate(doc.get("polarizers", [])))
    lamps = tuple(_lamp(ctx, d, ["lamps", i]) for i, d in enumerate(doc.get("lamps", [])))
    camera = _camera(ctx, doc["camera"], [s.name for s in screens], ["camera"])

    r = doc.get("render", {})
    spectral = _spectral(ctx, r.get("spectral"), ["render", "spectral"])
    render = M.RenderSettings(int(r.get("depth", DEFAULT_DEPTH)), int(r.get("spp", DEFAULT_SPP)),
                              int(r.get("seed", 0)), spectral)
    scene = M.Scene(
        path=file, name=doc["scene"]["name"], description=doc["scene"].get("description", ""),
        source=doc["scene"].get("source", ""), box=box, texture=texture, crystals=crystals,
        plates=plates, filters=filters, screens=screens, polarizers=polarizers, lamps=lamps,
        camera=camera, render=render,
        effects_force=dict(doc.get("effects", {}).get("force", {})),
        sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(), document=doc)
    # every dispersion formula must be valid over the spectral range
    lo, hi = spectral.span_nm()
    mats = [(f"crystals[{i}].material", c.material) for i, c in enumerate(crystals)]
    mats += [(f"plates[{i}].layers[{j}].material", layer.material)
             for i, p in enumerate(plates) for j, layer in enumerate(p.layers)]
    for where, mat in mats:
        if mat.valid_nm is not None and (lo < mat.valid_nm[0] or hi > mat.valid_nm[1]):
            raise ctx.error(["render", "spectral"],
                            f"wavelengths {lo:g}-{hi:g} nm reach outside {mat.valid_nm[0]:g}-"
                            f"{mat.valid_nm[1]:g} nm, where the dispersion formula of "
                            f"'{mat.name}' ({where}) is valid")
    return scene


def resolve_scene_path(path: str | Path) -> Path:
    """The file a scene argument names: a path, or a bare bundled name (``"calcite_box"``)
    that is not an existing file, meaning ``data/scenes/<name>.toml``."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and len(p.parts) == 1:
        bundled = data_dir() / "scenes" / f"{p.name}.toml"
        if bundled.is_file():
            p = bundled
    return p


def load_scene(path: str | Path) -> M.Scene:
    """Load and check a TOML scene file (see ``docs/scene-format.md``).

    A bare name without a suffix that is not an existing file (``"calcite_box"``) loads
    the bundled scene ``data/scenes/<name>.toml``.
    """
    p = resolve_scene_path(path)
    if p.is_dir():
        raise UserError("this is a folder, not a scene file (a scene is a .toml file or a "
                        f"bundled name: {', '.join(bundled_scenes())})", file=str(p))
    if not p.is_file():
        raise UserError(f"scene file not found (bundled scenes: {', '.join(bundled_scenes())})",
                        file=str(p))
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read the scene: {exc.strerror}", file=str(p)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise UserError("the scene is not UTF-8 text", file=str(p), line=line) from None
    return loads_scene(text, p)


def bundled_scenes() -> list[str]:
    """Names of the scenes in ``data/scenes`` (without ``.toml``), except test tables."""
    return sorted(q.stem for q in (data_dir() / "scenes").glob("*.toml")
                  if q.stem != "numerical_tests")
