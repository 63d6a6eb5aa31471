"""Write a scene as a Mitsuba 3 XML scene (``crystalbox export-mitsuba``).

Mitsuba 3 has no crystal model, so what it can render is an *approximation* of a
crystal scene, and every approximation is returned as a warning (the CLI prints them):

* crystals and plate layers become ``dielectric`` surfaces with one stated index: the
  isotropic index, or for anisotropic media the ordinary index ``n_o`` (uniaxial) or
  ``n_beta`` (biaxial), all at the reference wavelength (589.3 nm); dispersion,
  birefringence and thin-plate interference are lost;
* walls are rectangles with an ``area`` emitter (one-sided: Mitsuba's area lights emit
  on the side of the normal, which points into the box) and a black ``diffuse`` BSDF
  (they absorb and do not reflect, as in the paper); textures are written as linear
  OpenEXR bitmaps (nearest filtering keeps cell edges sharp) inside Mitsuba's ``d65``
  texture, which loads in every variant: the RGB variants read the bitmap's linear sRGB as
  is, the spectral ones upsample each texel (Jakob & Hanika 2019) times the D65 spectrum,
  as Mitsuba does for an RGB emitter, so a texel renders back to its own colour up to the
  upsampling's round trip (under 1 % for the bundled texture's colours). Texels above 1
  are clipped by the spectral variants' reflectance upsampling (warned). Mitsuba's walls
  are opaque from outside too, so a camera outside the box is flagged;
* the paper's pinhole and the OpenCV camera become ``perspective``, a thin lens
  ``thinlens`` (:meth:`crystalbox.camera.Camera.mitsuba_sensor`: field of view along x
  ``2 atan(W / 2 fx)``, the principal point as Mitsuba's offsets); lens distortion and
  ``fx != fy`` are not exported (warned);
* conoscope and screen cameras have no Mitsuba sensor: they become ``orthographic``
  views of the specimen / screen (warned);
* polarizers become rectangles with Mitsuba's ``polarizer`` BSDF (effective only in the
  ``*_polarized`` variants); filters black meshes; screens ``diffuse`` rectangles;
* ``max_depth`` = ``depth + 1``: Mitsuba counts the emitter hit as a path vertex, so
  ``depth`` interactions plus the emitter.

Parameters ``spp``, ``resx``, ``resy`` and ``max_depth`` are XML defaults that Mitsuba can
override (``mitsuba -D spp=16 scene.xml`` or ``mi.load_file(path, spp=16)``).

Files: ``OUT.xml`` and a folder ``OUT_files/`` with PLY meshes and EXR textures, named
relative to the XML so the pair can be moved together.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..camera import intrinsic_matrix
from ..errors import UserError
from . import model as M
from .geometry import write_ply
from .texture import read_image_linear

REFERENCE_NM = 589.3


def _fmt(x) -> str:
    return f"{float(x):.9g}"


def _vec(v) -> str:
    return ", ".join(_fmt(x) for x in v)


def _matrix(m4) -> str:
    return " ".join(_fmt(x) for x in np.asarray(m4, float).reshape(-1))


def _write_exr(path: Path, rgb: np.ndarray) -> None:
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}).write(str(path))


def _rect_to_world(center, u, v, half_u, half_v, normal=None):
    """4x4 matrix taking Mitsuba's rectangle [-1, 1]^2 (normal +z) onto a world rectangle
    spanned by ``u``, ``v`` around ``center``, with its normal along ``normal`` (default
    ``cross(u, v)``). When ``cross(u, v)`` opposes ``normal`` the local x runs along
    ``-u`` (keeping the transform a rotation) and ``flipped`` is True: an image on it must
    then be mirrored left-right. Returns ``(matrix, flipped)``."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    n = np.cross(u, v)
    flipped = normal is not None and float(np.dot(n, normal)) < 0
    if flipped:
        u, n = -u, -n
    T = np.eye(4)
    T[:3, 0] = u * half_u
    T[:3, 1] = v * half_v
    T[:3, 2] = n / np.linalg.norm(n)
    T[:3, 3] = center
    return T, flipped


def _wall_image(scene: M.Scene, wall: M.Wall, px_per_mm: float) -> np.ndarray:
    """Rasterise a wall (image column j along u_axis, row i along v_axis)."""
    a, b = wall.size_mm
    W = max(1, int(round(a * px_per_mm)))
    H = max(1, int(round(b * px_per_mm)))
    s = (np.arange(W) + 0.5) * (a / W)
    t = (np.arange(H) + 0.5) * (b / H)
    ss, tt = np.meshgrid(s, t)
    pts = wall.origin + ss[..., None] * wall.u_axis + tt[..., None] * wall.v_axis
    u, v = scene.texture.from_world(pts)
    return scene.texture.layout.sample(u, v, outside_rgb=wall.rgb)


def _index(material, wl=REFERENCE_NM) -> float:
    n = [float(x) for x in material.principal_indices(wl)]
    if material.kind == "uniaxial":
        return n[0]
    if material.kind == "biaxial":
        return n[1]
    return n[0]


def _crystal_warning(label, material, wl=REFERENCE_NM) -> str | None:
    n = _index(material, wl)
    if material.kind == "uniaxial":
        return (f"{label}: Mitsuba has no crystal model; {material.name} is exported as an "
                f"isotropic dielectric with n = n_o({wl:g} nm) = {n:.5f} (no birefringence, "
                "no dispersion)")
    if material.kind == "biaxial":
        return (f"{label}: Mitsuba has no crystal model; {material.name} is exported as an "
                f"isotropic dielectric with n = n_beta({wl:g} nm) = {n:.5f} (no birefringence, "
                "no conical refraction)")
    if material.dispersive:
        return (f"{label}: Mitsuba's dielectric has one index; {material.name} is exported with "
                f"n({wl:g} nm) = {n:.5f} (no dispersion)")
    return None


def to_mitsuba_xml(scene: M.Scene, out_xml: str | Path) -> list[str]:
    """Write ``out_xml`` (and ``<stem>_files/``); return the list of warnings."""
    out_xml = Path(out_xml)
    files = out_xml.with_name(out_xml.stem + "_files")
    try:
        files.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {files}: {exc.strerror}", file=str(out_xml)) from None
    rel = files.name
    warnings: list[str] = []
    n_amb = float(scene.ambient.principal_indices(REFERENCE_NM)[0])
    x: list[str] = ['<?xml version="1.0" encoding="utf-8"?>',
                    f"<!-- written by crystalbox export-mitsuba from {scene.path} "
                    f"(sha256 {scene.sha256[:16]}...) -->",
                    '<scene version="3.0.0">']
    r = scene.render
    cam = scene.camera
    x.append(f'  <default name="spp" value="{r.spp}"/>')
    x.append(f'  <default name="resx" value="{cam.width_px}"/>')
    x.append(f'  <default name="resy" value="{cam.height_px}"/>')
    x.append(f'  <default name="max_depth" value="{r.depth + 1}"/>')
    x.append(f'  <integrator type="path"><integer name="max_depth" value="$max_depth"/>'
             "</integrator>")
    x += _sensor(scene, warnings)

    # -- box walls
    if scene.box is not None:
        for wall in scene.box.walls.values():
            a, b = wall.size_mm
            center = wall.origin + a / 2 * wall.u_axis + b / 2 * wall.v_axis
            T, flipped = _rect_to_world(center, wall.u_axis, wall.v_axis, a / 2, b / 2,
                                        wall.inward_normal)
            x.append(f'  <shape type="rectangle" id={quoteattr("wall-" + wall.name)}>')
            x.append(f'    <transform name="to_world"><matrix value="{_matrix(T)}"/></transform>')
            x.append('    <bsdf type="diffuse"><rgb name="reflectance" value="0, 0, 0"/></bsdf>')
            if wall.emits:
                if wall.kind == "rgb":
                    rgb = np.asarray(wall.rgb) * wall.scale
                    x.append(f'    <emitter type="area"><rgb name="radiance" value="{_vec(rgb)}"/>'
                             "</emitter>")
                else:
                    if wall.kind == "layout":
                        cell = scene.texture.layout.cell_mm
                        px = min(16.0 / cell, 4096.0 / max(a, b))
                        img = _wall_image(scene, wall, px)
                    else:
                        img = read_image_linear(wall.image)
                    name = f"wall-{wall.name}.exr"
                    # Mitsuba's rectangle has uv = ((x+1)/2, (y+1)/2) and its bitmap puts
                    # v = 0 at the image's first row; our images have row 0 at the wall
                    # origin and column 0 there too, so a flipped local x mirrors them.
                    # (Checked in tests/scenes/test_mitsuba_export.py against the layout.)
                    if flipped:
                        img = img[:, ::-1]
                    img = img * wall.scale
                    _write_exr(files / name, img)
                    if float(np.max(img)) > 1:
                        warnings.append(
                            f"wall '{wall.name}': its texture exceeds 1 (max "
                            f"{float(np.max(img)):.3g}); Mitsuba's spectral variants upsample a "
                            "bitmap as a reflectance and clip each channel to [0, 1], so there "
                            "it renders dimmer than in the RGB variants")
                    # d65 x bitmap: what Mitsuba does itself for an RGB emitter colour, so that
                    # in the spectral variants RGB (1, 1, 1) stays white (a bare bitmap is
                    # upsampled under illuminant E and comes out pink); the RGB variants read
                    # d65 as the identity
                    x.append('    <emitter type="area"><texture name="radiance" type="d65">')
                    x.append('      <texture name="texture" type="bitmap">')
                    src = quoteattr(rel + "/" + name)
                    x.append(f'        <string name="filename" value={src}/>')
                    x.append('        <string name="filter_type" value="nearest"/>')
                    x.append("      </texture>")
                    x.append("    </texture></emitter>")
            x.append("  </shape>")
        o = _camera_origin(scene.camera)
        if o is not None:
            W, D, H = scene.box.size_mm
            if not (abs(o[0]) < W / 2 and abs(o[1]) < D / 2 and 0 < o[2] < H):
                warnings.append("the camera is outside the box: crystalbox's walls are "
                                "transparent from outside, Mitsuba's rectangles are not")

    # -- crystals
    for c in scene.crystals:
        V, F, _ = c.mesh()
        name = f"crystal-{_safe(c.name)}.ply"
        write_ply(files / name, V, F)
        w = _crystal_warning(f"crystal '{c.name}'", c.material)
        if w:
            warnings.append(w)
        x.append(f'  <shape type="ply" id={quoteattr("crystal-" + c.name)}>')
        x.append(f'    <string name="filename" value={quoteattr(rel + "/" + name)}/>')
        x.append('    <boolean name="face_normals" value="true"/>')
        x.append(f'    <bsdf type="dielectric"><float name="int_ior" value="{_fmt(_index(c.material))}"/>'
                 f'<float name="ext_ior" value="{_fmt(n_amb)}"/></bsdf>')
        x.append("  </shape>")

    # -- plates: one dielectric rectangle per interface, black (or glass) edges
    for p in scene.plates:
        w_, d_ = p.size_mm
        R, t = p.pose.rotation, p.pose.translation
        zs = p.interfaces_z_mm()
        above = [None] + list(p.layers)
        below = list(p.layers) + [None]
        for k, z in enumerate(zs):
            n_top = n_amb if above[k] is None else _index(above[k].material)
            n_bot = n_amb if below[k] is None else _index(below[k].material)
            center = R @ np.array([0.0, 0.0, z]) + t
            T, _ = _rect_to_world(center, R[:, 0], R[:, 1], w_ / 2, d_ / 2)
            x.append(f'  <shape type="rectangle" id={quoteattr(f"plate-{p.name}-interface-{k}")}>')
            x.append(f'    <transform name="to_world"><matrix value="{_matrix(T)}"/></transform>')
            x.append(f'    <bsdf type="dielectric"><float name="int_ior" value="{_fmt(n_bot)}"/>'
                     f'<float name="ext_ior" value="{_fmt(n_top)}"/></bsdf>')
            x.append("  </shape>")
        for layer in p.layers:
            w = _crystal_warning(f"plate '{p.name}' layer '{layer.name}'", layer.material)
            if w:
                warnings.append(w)
        if p.coherent:
            warnings.append(f"plate '{p.name}': thin-plate interference is not modelled by "
                            "Mitsuba (incoherent dielectric interfaces)")
        # edges: black quads
        h = p.thickness_mm
        for k, (cx, cy, ux, uy, half) in enumerate((
                (0, -d_ / 2, 1, 0, w_ / 2), (w_ / 2, 0, 0, 1, d_ / 2),
                (0, d_ / 2, -1, 0, w_ / 2), (-w_ / 2, 0, 0, -1, d_ / 2))):
            center = R @ np.array([cx, cy, h / 2]) + t
            u = R @ np.array([ux, uy, 0.0])
            v = R @ np.array([0.0, 0.0, 1.0])
            T, _ = _rect_to_world(center, u, v, half, h / 2)
            x.append(f'  <shape type="rectangle" id={quoteattr(f"plate-{p.name}-edge-{k}")}>')
            x.append(f'    <transform name="to_world"><matrix value="{_matrix(T)}"/></transform>')
            x.append('    <boolean name="flip_normals" value="false"/>')
            x.append('    <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" '
                     'value="0, 0, 0"/></bsdf></bsdf>')
            x.append("  </shape>")
        if p.edges == "polished":
            warnings.append(f"plate '{p.name}': polished edges are exported as black")

    # -- filters, screens, polarizers
    for f in scene.filters:
        V, F, _ = f.mesh()
        name = f"filter-{_safe(f.name)}.ply"
        write_ply(files / name, V, F)
        x.append(f'  <shape type="ply" id={quoteattr("filter-" + f.name)}>')
        x.append(f'    <string name="filename" value={quoteattr(rel + "/" + name)}/>')
        x.append('    <boolean name="face_normals" value="true"/>')
        x.append('    <bsdf type="diffuse"><rgb name="reflectance" value="0, 0, 0"/></bsdf>')
        x.append("  </shape>")
    for s in scene.screens:
        x += _rect_shape("screen-" + s.name, s.size_mm, s.pose,
                         f'<bsdf type="diffuse"><rgb name="reflectance" value="{_vec(s.reflectance)}"/></bsdf>')
    for pz in scene.polarizers:
        x += _rect_shape("polarizer-" + pz.name, pz.size_mm, pz.pose,
                         f'<bsdf type="polarizer"><float name="theta" value="{_fmt(pz.angle_deg)}"/></bsdf>')
    if scene.polarizers:
        warnings.append("polarizers act only in Mitsuba's *_polarized variants")

    # -- lamps
    for lamp in scene.lamps:
        x += _lamp(lamp, warnings)
    x.append("</scene>")
    try:
        out_xml.write_text("\n".join(x) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot write: {exc.strerror}", file=str(out_xml)) from None
    return warnings


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name)


def _camera_origin(cam):
    pose = getattr(cam, "pose", None)
    return None if pose is None else pose.origin


def _film(cam, spp, seed):
    return [f'    <sampler type="independent"><integer name="sample_count" value="$spp"/>'
            f'<integer name="seed" value="{seed}"/></sampler>',
            '    <film type="hdrfilm"><integer name="width" value="$resx"/>'
            '<integer name="height" value="$resy"/>'
            '<string name="pixel_format" value="rgb"/>'
            '<rfilter type="box"/></film>']


def _sensor(scene, warnings) -> list[str]:
    cam, r = scene.camera, scene.render
    x = []
    if isinstance(cam, (M.PinholeCamera, M.OpenCVCamera, M.ThinLensCamera)):
        if isinstance(cam, M.PinholeCamera) and cam.aperture_mm > 0:
            warnings.append("pinhole aperture R > 0 (forward tracing) is exported as an ideal "
                            "pinhole")
        c = cam.to_camera()
        if c.has_distortion:
            warnings.append("lens distortion is not exported (Mitsuba's perspective sensor has "
                            "none)")
        if abs(c.fx / c.fy - 1) > 1e-6:
            warnings.append(f"fx = {c.fx:g} != fy = {c.fy:g}: Mitsuba assumes square pixels; "
                            "fov is taken from fx")
            c = replace(c, K=intrinsic_matrix(c.fx, c.fx, c.cx, c.cy))
        m = c.mitsuba_sensor()
        x.append(f'  <sensor type="{m["type"]}">')
        x.append(f'    <float name="fov" value="{_fmt(m["fov"])}"/>')
        x.append('    <string name="fov_axis" value="x"/>')
        for k in ("principal_point_offset_x", "principal_point_offset_y", "aperture_radius",
                  "focus_distance", "near_clip", "far_clip"):
            if k in m:
                x.append(f'    <float name="{k}" value="{_fmt(m[k])}"/>')
        x.append(f'    <transform name="to_world"><matrix value="{_matrix(m["to_world"])}"/>'
                 "</transform>")
    elif isinstance(cam, M.ScreenCamera):
        s = scene.screen(cam.screen)
        w_, d_ = s.size_mm
        n = s.normal
        o = s.pose.translation + 10.0 * n
        up = s.pose.direction([0.0, 1.0, 0.0])
        warnings.append(f"the screen camera is exported as an orthographic view of screen "
                        f"'{s.name}' (radiance of the matte screen, proportional to its irradiance)")
        x.append('  <sensor type="orthographic">')
        x.append('    <float name="near_clip" value="0.001"/><float name="far_clip" value="20"/>')
        x.append(f'    <transform name="to_world"><scale x="{_fmt(w_ / 2)}" y="{_fmt(d_ / 2)}"/>'
                 f'<lookat origin="{_vec(o)}" target="{_vec(s.pose.translation)}" up="{_vec(up)}"/>'
                 "</transform>")
    else:  # conoscope
        warnings.append("the conoscope has no Mitsuba sensor: exported as an orthographic view "
                        "along its axis (the direction mapping sin(theta) = NA r/r_max is lost)")
        axis = cam.axis
        o = cam.focus_mm + 50.0 * axis
        half = 5.0
        x.append('  <sensor type="orthographic">')
        x.append('    <float name="near_clip" value="0.001"/><float name="far_clip" value="1000"/>')
        x.append(f'    <transform name="to_world"><scale x="{half}" y="{half}"/>'
                 f'<lookat origin="{_vec(o)}" target="{_vec(cam.focus_mm)}" up="{_vec(cam.up)}"/>'
                 "</transform>")
    x += _film(cam, r.spp, r.seed)
    x.append("  </sensor>")
    return x


def _spectrum(name, spectrum, scale, warnings, label) -> str:
    if isinstance(spectrum, tuple):
        return f'<rgb name="{name}" value="{_vec(np.asarray(spectrum) * scale)}"/>'
    if spectrum == "E":
        return f'<spectrum name="{name}" value="{_fmt(scale)}"/>'
    if spectrum == "D65":
        # an RGB white emitter is D65 in Mitsuba's spectral variants (srgb_d65 upsampling)
        return f'<rgb name="{name}" value="{_vec([scale] * 3)}"/>'
    warnings.append(f"lamp '{label}': illuminant A is exported as a 2856 K blackbody "
                    "(spectral variants only)")
    return (f'<spectrum type="blackbody" name="{name}"><float name="temperature" value="2856"/>'
            f'<float name="scale" value="{_fmt(scale)}"/></spectrum>')


def _rect_shape(shape_id: str, size_mm, pose, bsdf: str) -> list[str]:
    """A Mitsuba rectangle of ``size_mm`` (width, depth) placed by ``pose`` (its x, y axes span it)."""
    R, t = pose.rotation, pose.translation
    T, _ = _rect_to_world(t, R[:, 0], R[:, 1], size_mm[0] / 2, size_mm[1] / 2)
    return [f'  <shape type="rectangle" id={quoteattr(shape_id)}>',
            f'    <transform name="to_world"><matrix value="{_matrix(T)}"/></transform>',
            f"    {bsdf}",
            "  </shape>"]


def _lamp(lamp: M.Lamp, warnings) -> list[str]:
    if lamp.polarization != "unpolarized":
        warnings.append(f"lamp '{lamp.name}': polarized emission is not exported (unpolarized)")
    p, d = lamp.position_mm, lamp.direction
    if lamp.kind == "point":
        return [f'  <emitter type="point"><point name="position" value="{_vec(p)}"/>'
                f'{_spectrum("intensity", lamp.spectrum, lamp.scale, warnings, lamp.name)}</emitter>']
    if lamp.kind == "spot":
        up = [0, 0, 1] if abs(d[2]) < 0.9 else [0, 1, 0]
        return [f'  <emitter type="spot"><float name="cutoff_angle" value="{_fmt(lamp.cone_half_angle_deg)}"/>'
                f'<transform name="to_world"><lookat origin="{_vec(p)}" target="{_vec(p + d)}" '
                f'up="{_vec(up)}"/></transform>'
                f'{_spectrum("intensity", lamp.spectrum, lamp.scale, warnings, lamp.name)}</emitter>']
    if lamp.kind == "directional":
        return [f'  <emitter type="directional"><vector name="direction" value="{_vec(d)}"/>'
                f'{_spectrum("irradiance", lamp.spectrum, lamp.scale, warnings, lamp.name)}</emitter>']
    if lamp.cone_half_angle_deg < 90:
        warnings.append(f"lamp '{lamp.name}': the emission cone of the area lamp is not exported "
                        "(Mitsuba's area light is Lambertian)")
    # rectangle whose normal is the emission direction
    ref = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    u = ref - (ref @ d) * d
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    T, _ = _rect_to_world(p, u, v, lamp.size_mm[0] / 2, lamp.size_mm[1] / 2)
    return [f'  <shape type="rectangle" id={quoteattr("lamp-" + lamp.name)}>',
            f'    <transform name="to_world"><matrix value="{_matrix(T)}"/></transform>',
            '    <bsdf type="diffuse"><rgb name="reflectance" value="0, 0, 0"/></bsdf>',
            f'    <emitter type="area">{_spectrum("radiance", lamp.spectrum, lamp.scale, warnings, lamp.name)}'
            "</emitter>",
            "  </shape>"]
