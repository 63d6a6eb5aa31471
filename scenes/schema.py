"""JSON Schema (draft 2020-12) of the TOML scene format, version 1.

The schema checks structure, types, ranges and unknown fields; the loader
(:mod:`crystalbox.scenes.loader`) checks what a schema cannot (materials exist, files
exist inside the scene folder, geometry is convex, rotations are orthonormal, M/N =
sw/sh). Every property has a ``description`` that names its unit; the loader quotes it
in error messages, and ``docs/scene-format.md`` documents the same fields.

Unit convention: lengths in millimetres (``*_mm``), wavelengths in nanometres
(``*_nm``), angles in degrees (``*_deg``); direction vectors are unit-free and need not
be normalised.
"""
from __future__ import annotations

import copy

FORMAT = "crystalbox-scene/1"


def _num(desc, minimum=None, exclusive_min=None, maximum=None, exclusive_max=None):
    s = {"type": "number", "description": desc}
    if minimum is not None:
        s["minimum"] = minimum
    if exclusive_min is not None:
        s["exclusiveMinimum"] = exclusive_min
    if maximum is not None:
        s["maximum"] = maximum
    if exclusive_max is not None:
        s["exclusiveMaximum"] = exclusive_max
    return s


def _int(desc, minimum=None):
    s = {"type": "integer", "description": desc}
    if minimum is not None:
        s["minimum"] = minimum
    return s


def _vec(n, desc, item=None):
    return {"type": "array", "items": item or {"type": "number"}, "minItems": n,
            "maxItems": n, "description": desc}


def _str(desc, enum=None):
    s = {"type": "string", "description": desc}
    if enum is not None:
        s["enum"] = list(enum)
    return s


def _obj(props, required=(), desc=""):
    return {"type": "object", "properties": props, "required": list(required),
            "additionalProperties": False, "description": desc}


RGB = _vec(3, "linear sRGB triple, each >= 0 (radiance relative to white = 1)",
           {"type": "number", "minimum": 0})
DIRECTION = _vec(3, "direction vector [x, y, z] (unit-free, normalised by the loader)")
POINT = _vec(3, "point [x, y, z] in millimetres")

ROTATION_STEP = _obj({
    "axis": DIRECTION,
    "angle_deg": _num("rotation angle about axis in degrees, right-handed"),
}, required=("axis", "angle_deg"), desc="a rotation about an axis through the origin")

ROTATE = {"type": "array", "items": ROTATION_STEP,
          "description": "rotations applied in order, first to last (degrees)"}

MATRIX3 = {"type": "array", "minItems": 3, "maxItems": 3,
           "items": _vec(3, "matrix row"), "description": "3x3 rotation matrix, rows"}

POSE_PROPS = {
    "position_mm": _vec(3, "where the object's local origin lies in the world, in mm"),
    "rotate": ROTATE,
}

ORIENTATION = _obj({
    "optic_axis": {"description": "uniaxial: optic axis direction in the object's local "
                                  "frame, or \"c\" for the trigonal axis of a rhombohedron",
                   "anyOf": [DIRECTION, {"type": "string", "enum": ["c"]}]},
    "reference": _vec(3, "uniaxial: a direction fixing the crystal x axis about the "
                         "optic axis (only matters for absorbing media); default local x"),
    "principal_axes": {"type": "array", "minItems": 3, "maxItems": 3,
                       "items": _vec(3, "axis"),
                       "description": "crystal axes x, y, z (rows; alpha, beta, gamma for "
                                      "biaxial, z = optic axis for uniaxial) in the local "
                                      "frame; orthonormal"},
    "rotation": {"description": "rotation taking the local axes to the crystal axes: "
                                "a list of {axis, angle_deg} steps or a 3x3 matrix",
                 "anyOf": [ROTATE, MATRIX3]},
    "binormal": DIRECTION | {"description": "biaxial: direction (local frame) of binormal 1"},
    "axial_plane": DIRECTION | {"description": "biaxial, with binormal: a direction in the "
                                               "plane of the two binormals, on the side of "
                                               "binormal 2; default local x"},
    "reference_nm": _num("wavelength (nm) at which binormal directions are computed; "
                         "default 589.3", exclusive_min=0),
}, desc="crystal orientation: exactly one of optic_axis, principal_axes, rotation, "
        "binormal (default: crystal axes = local axes)")

MATERIAL = {"description": "a bundled material name (data/materials) or an inline material "
                           "table (kind, index, ...)",
            "anyOf": [{"type": "string"}, {"type": "object"}]}

SHAPE = _obj({
    "kind": _str("how the solid is given", ["planes", "vertices", "rhombohedron", "mesh"]),
    "planes": {"type": "array", "minItems": 4, "description": "planes: half-spaces "
               "normal . x <= offset_mm (local frame), one per face",
               "items": _obj({"normal": DIRECTION,
                              "offset_mm": _num("plane offset along the normal in mm"),
                              "name": _str("face name")}, required=("normal", "offset_mm"))},
    "vertices_mm": {"type": "array", "minItems": 4, "items": POINT,
                    "description": "vertices: corners of the convex solid (mm, local frame)"},
    "face_names": {"type": "array", "items": {"type": "string"},
                   "description": "vertices: names of the hull faces in the documented order"},
    "edges_mm": _vec(3, "rhombohedron: the three edge lengths a, b, c in mm",
                     {"type": "number", "exclusiveMinimum": 0}),
    "obtuse_deg": _num("rhombohedron: obtuse face angle in degrees (calcite 101.9167 = "
                       "101 deg 55 min)", exclusive_min=90, exclusive_max=120),
    "file": _str("mesh: PLY or OBJ file, relative to the scene file's folder (or data:...)"),
    "scale": _num("mesh: factor from file units to mm; default 1", exclusive_min=0),
}, required=("kind",), desc="the crystal's solid")

CRYSTAL = _obj({
    "name": _str("name used in messages and outputs"),
    "material": MATERIAL,
    "shape": SHAPE,
    "orientation": ORIENTATION,
    **POSE_PROPS,
}, required=("name", "material", "shape"), desc="a solid crystal")

LAYER = _obj({
    "name": _str("layer name"),
    "material": MATERIAL,
    "thickness_mm": _num("layer thickness in mm (> 0)", exclusive_min=0),
    "orientation": ORIENTATION,
}, required=("material", "thickness_mm"), desc="one layer of a plate, top first")

PLATE = _obj({
    "name": _str("plate name"),
    "size_mm": _vec(2, "lateral size [width, depth] in mm", {"type": "number",
                                                              "exclusiveMinimum": 0}),
    "coherent": {"type": "boolean", "description": "thin coherent plate: interference of "
                                                   "the eigenwaves; default false"},
    "edges": _str("lateral edges: black (absorbing, default) or polished",
                  ["black", "polished"]),
    "layers": {"type": "array", "minItems": 1, "items": LAYER,
               "description": "layers from top (+z) to bottom"},
    **POSE_PROPS,
}, required=("name", "size_mm", "layers"), desc="a plane-parallel plate or layer stack")

FILTER = _obj({
    "name": _str("filter name"),
    "thickness_mm": _num("sheet thickness h in mm (> 0)", exclusive_min=0),
    "size_mm": _vec(2, "lateral size [width, depth] in mm", {"type": "number",
                                                              "exclusiveMinimum": 0}),
    "holes": {"type": "array", "items": _obj({
        "center_mm": _vec(2, "hole centre [x, y] in the filter's local frame, mm"),
        "radius_mm": _num("hole radius R in mm (> 0)", exclusive_min=0),
    }, required=("radius_mm",)), "description": "circular pinholes through the sheet"},
    **POSE_PROPS,
}, required=("name", "thickness_mm", "size_mm"), desc="an opaque sheet with pinholes")

SCREEN = _obj({
    "name": _str("screen name"),
    "size_mm": _vec(2, "[width, depth] in mm", {"type": "number", "exclusiveMinimum": 0}),
    "reflectance": RGB | {"description": "Lambertian reflectance (linear RGB); default "
                                         "[0.8, 0.8, 0.8]"},
    **POSE_PROPS,
}, required=("name", "size_mm"), desc="a matte screen, lit side +z (local)")

POLARIZER = _obj({
    "name": _str("polarizer name"),
    "role": _str("polarizer (before the specimen) or analyzer (after)",
                 ["polarizer", "analyzer"]),
    "angle_deg": _num("transmission axis angle in degrees, from local x towards local y"),
    "size_mm": _vec(2, "[width, depth] in mm", {"type": "number", "exclusiveMinimum": 0}),
    "extinction": _num("transmittance of the crossed component (0 = ideal); default 0",
                       minimum=0, maximum=1),
    **POSE_PROPS,
}, required=("name", "angle_deg", "size_mm"), desc="an ideal linear polarizer sheet")

SPECTRUM = {"description": "E, D65, A (CIE illuminants) or a linear RGB triple",
            "anyOf": [{"type": "string", "enum": ["E", "D65", "A"]}, RGB]}

LAMP = _obj({
    "name": _str("lamp name"),
    "kind": _str("point, spot, directional or area", ["point", "spot", "directional", "area"]),
    "position_mm": POINT,
    "direction": DIRECTION | {"description": "direction the light travels (spot, "
                                             "directional, area)"},
    "cone_half_angle_deg": _num("half-angle of the emission cone in degrees (spot: "
                                "required; area: optional, default 90)", exclusive_min=0,
                                maximum=90),
    "size_mm": _vec(2, "area lamp size [width, depth] in mm", {"type": "number",
                                                                "exclusiveMinimum": 0}),
    "spectrum": SPECTRUM,
    "scale": _num("radiance (area) or intensity (point, spot) or irradiance (directional) "
                  "multiplier; default 1", minimum=0),
    "polarization": _str("unpolarized (default) or linear:<angle_deg> about the direction"),
}, required=("name", "kind"), desc="a light source besides the box walls")

WALL = {"description": "\"black\", or a table with exactly one of rgb, image, layout",
        "anyOf": [
            {"type": "string", "enum": ["black"]},
            _obj({"rgb": RGB, "scale": _num("radiance multiplier; default 1", minimum=0)},
                 required=("rgb",)),
            _obj({"image": _str("image file (PNG/EXR/...), relative to the scene folder"),
                  "scale": _num("radiance multiplier; default 1", minimum=0)},
                 required=("image",)),
            _obj({"layout": {"type": "boolean", "const": True,
                             "description": "the [texture] layout lies on this wall"},
                  "background_rgb": RGB | {"description": "colour outside the layout; "
                                                          "default black"},
                  "scale": _num("radiance multiplier; default 1", minimum=0)},
                 required=("layout",)),
        ]}

BOX = _obj({
    "size_mm": _vec(3, "[W, D, H] in mm: x from -W/2 to W/2, y from -D/2 to D/2, z from 0 "
                       "to H", {"type": "number", "exclusiveMinimum": 0}),
    "medium": MATERIAL | {"description": "material filling the box; default vacuum"},
    "walls": _obj({w: WALL for w in ("bottom", "top", "front", "back", "left", "right")},
                  desc="walls not listed are black"),
    "wall_thickness_mm": {
        "description": "thickness of the photographed box's side walls in mm (>= 0; default "
                       "0), growing outward from the inner size: one number for all, or a "
                       "table per wall (front, back, left, right; walls not listed 0)",
        "anyOf": [
            _num("wall thickness in mm, >= 0", minimum=0),
            _obj({w: _num(f"thickness of the {w} wall in mm, >= 0", minimum=0)
                  for w in ("front", "back", "left", "right")},
                 desc="thickness per side wall in mm"),
        ]},
}, required=("size_mm",), desc="the box of one-sided emitting walls (section 4.3.1)")

TEXTURE = {"type": "object", "description": "the texture layout (crystalbox.scenes.texture) "
                                            "plus its placement",
           "properties": {
               "rows": _int("number of cell rows", 1),
               "cols": _int("number of cell columns", 1),
               "cell_mm": _num("cell side in mm", exclusive_min=0),
               "border_cells": _int("grey border width in cells (paper: 3)", 0),
               "placement": _obj({
                   "wall": _str("wall the layout lies on; default bottom",
                                ["bottom", "top", "front", "back", "left", "right"]),
                   "center_mm": _vec(2, "layout centre in the wall's (s, t) coordinates, "
                                        "mm from the wall's origin corner; default the "
                                        "wall's centre"),
                   "rotation_deg": _num("turn about the wall's inward normal, degrees; "
                                        "default 0"),
               }, desc="where the layout lies"),
           },
           "required": ["rows", "cols", "cell_mm"]}

CAMERA_POSE = _obj({
    "look_at": _obj({"origin_mm": POINT, "target_mm": POINT, "up": DIRECTION},
                    required=("origin_mm", "target_mm"), desc="camera at origin looking at "
                                                             "target; up default +z"),
    "R": MATRIX3 | {"description": "OpenCV rotation, x_cam = R x_world + t"},
    "t_mm": _vec(3, "OpenCV translation in mm"),
}, desc="pose: look_at, or R with t_mm (OpenCV convention)")

RES = _vec(2, "[M, N] image width and height in pixels", {"type": "integer", "minimum": 1})

CAMERA = {"type": "object", "description": "the camera; fields depend on kind",
          "properties": {
              "kind": _str("pinhole, thin_lens, opencv, conoscope, screen",
                           ["pinhole", "thin_lens", "opencv", "conoscope", "screen"])},
          "required": ["kind"]}

CAMERA_KINDS = {
    "pinhole": _obj({
        "kind": _str("pinhole"), "resolution": RES,
        "sw_mm": _num("back-wall (sensor) width sw in mm", exclusive_min=0),
        "sh_mm": _num("back-wall height sh in mm", exclusive_min=0),
        "zn_mm": _num("depth zn of the camera obscura in mm (= focal length)",
                      exclusive_min=0),
        "aperture_mm": _num("aperture diameter R in mm (0: backward tracing)", minimum=0),
        "pose": CAMERA_POSE,
    }, required=("kind", "resolution", "sw_mm", "sh_mm", "zn_mm", "pose")),
    "thin_lens": _obj({
        "kind": _str("thin_lens"), "resolution": RES,
        "focal_length_mm": _num("focal length in mm", exclusive_min=0),
        "sensor_mm": _vec(2, "sensor [width, height] in mm", {"type": "number",
                                                               "exclusiveMinimum": 0}),
        "f_number": _num("f-number N (aperture diameter = f / N)", exclusive_min=0),
        "focus_distance_mm": _num("distance of the plane in focus in mm", exclusive_min=0),
        "pose": CAMERA_POSE,
    }, required=("kind", "resolution", "focal_length_mm", "sensor_mm", "f_number",
                 "focus_distance_mm", "pose")),
    "opencv": _obj({
        "kind": _str("opencv"), "resolution": RES,
        "fx": _num("focal length in pixels along x", exclusive_min=0),
        "fy": _num("focal length in pixels along y", exclusive_min=0),
        "cx": _num("principal point x in pixels"),
        "cy": _num("principal point y in pixels"),
        "distortion": {"type": "array", "items": {"type": "number"}, "minItems": 4,
                       "maxItems": 8, "description": "OpenCV k1, k2, p1, p2[, k3[, k4, k5, "
                                                     "k6]]; default none"},
        "pose": CAMERA_POSE,
    }, required=("kind", "resolution", "fx", "fy", "cx", "cy", "pose")),
    "conoscope": _obj({
        "kind": _str("conoscope"), "resolution": RES,
        "na": _num("numerical aperture NA: sin(theta) = NA r / r_max", exclusive_min=0,
                   maximum=1),
        "focus_mm": POINT | {"description": "where the converging bundles focus (mm)"},
        "axis": DIRECTION | {"description": "from the specimen towards the observer"},
        "up": DIRECTION | {"description": "image up direction; default local +y"},
    }, required=("kind", "resolution", "na", "focus_mm", "axis")),
    "screen": _obj({
        "kind": _str("screen"), "resolution": RES,
        "screen": _str("name of the [[screens]] entry whose irradiance is recorded"),
    }, required=("kind", "resolution", "screen")),
}

SPECTRAL = _obj({
    "mode": _str("fixed or continuous", ["fixed", "continuous"]),
    "wavelengths_nm": {"type": "array", "minItems": 1, "items": {"type": "number",
                                                                  "exclusiveMinimum": 0},
                       "description": "fixed: explicit wavelengths in nm"},
    "count": _int("fixed: number of evenly spaced wavelengths over range_nm (paper: 21)", 1),
    "range_nm": _vec(2, "[min, max] wavelength in nm; default [380, 780]",
                     {"type": "number", "exclusiveMinimum": 0}),
}, required=("mode",), desc="spectral sampling")

RENDER = _obj({
    "depth": _int("maximum interactions per path (paper: 15); default 15", 1),
    "spp": _int("samples per pixel; default 64", 1),
    "seed": _int("random seed; default 0", 0),
    "spectral": SPECTRAL,
    "all_wavelengths": {"type": "boolean",
                        "description": "fixed set: every path carries all its wavelengths "
                                       "until it first disperses; default true"},
    "spectral_split": _int("children per path at its first dispersive interface, each on "
                           "its own wavelength (the fixed set's count: each once), as many as fit "
                           "the live-path budget; default 21",
                           1),
    "split_depth": _int("interface events at which every outgoing wave is followed (the "
                        "ray tree); default 1", 0),
    "split_threshold": _num("split children whose wave carries less than this fraction of "
                            "the power go on by Russian roulette; default 0.25", minimum=0,
                            exclusive_max=1),
    "sampler": _str("pixel positions and wavelengths: independent (PCG32) or stratified "
                    "(Owen-scrambled Sobol'); default stratified",
                    ["independent", "stratified"]),
}, desc="render settings")

EFFECT_NAMES = ("dispersion", "polarization", "birefringence", "conical_refraction",
                "interference", "absorption", "total_internal_reflection")

EFFECTS = _obj({
    "force": _obj({e: {"type": "boolean", "description": f"force {e} on or off"}
                   for e in EFFECT_NAMES}, desc="effects forced on (true) or off (false)"),
}, desc="effect overrides")

SCENE = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://crystalbox.invalid/schema/scene-1.json",
    "title": "crystalbox scene, format 1",
    "type": "object",
    "additionalProperties": False,
    "required": ["format", "scene", "camera"],
    "properties": {
        "format": {"const": FORMAT, "description": f"format tag, \"{FORMAT}\""},
        "scene": _obj({"name": _str("scene name"),
                       "description": _str("what the scene shows"),
                       "source": _str("where it comes from (paper section, ...)")},
                      required=("name",), desc="identification"),
        "box": BOX,
        "texture": TEXTURE,
        "crystals": {"type": "array", "items": CRYSTAL, "description": "[[crystals]]"},
        "plates": {"type": "array", "items": PLATE, "description": "[[plates]]"},
        "filters": {"type": "array", "items": FILTER, "description": "[[filters]]"},
        "screens": {"type": "array", "items": SCREEN, "description": "[[screens]]"},
        "polarizers": {"type": "array", "items": POLARIZER, "description": "[[polarizers]]"},
        "lamps": {"type": "array", "items": LAMP, "description": "[[lamps]]"},
        "camera": CAMERA,
        "render": RENDER,
        "effects": EFFECTS,
    },
}


def scene_schema() -> dict:
    """A copy of the scene schema (JSON-serialisable)."""
    return copy.deepcopy(SCENE)
