"""crystalbox.scenes: the scene format, its loader, effect analysis and Mitsuba export.

API summary
-----------
``load_scene(path) -> Scene``
    Load and check a TOML scene (``docs/scene-format.md``); a bare name such as
    ``"calcite_box"`` loads ``data/scenes/<name>.toml``. Bad input raises
    :class:`crystalbox.errors.UserError` naming file, line, field and what was expected.
``loads_scene(text, path) -> Scene``
    The same from a string (``path`` names it and anchors relative files).
``bundled_scenes() -> list[str]``
    Names of the bundled scenes.
``analyze(scene, force=None) -> EffectSet``
    Which effects (dispersion, polarization, birefringence, conical_refraction,
    interference, absorption, total_internal_reflection) the scene needs, each with a
    reason; ``force={"dispersion": False}`` overrides (flagged as an approximation when
    the scene has the effect). :func:`parse_force` reads ``["dispersion=off", ...]``.
``to_mitsuba_xml(scene, out_xml) -> list[str]``
    Write a Mitsuba 3 XML scene (approximations returned as warnings).

The :class:`Scene` (``crystalbox.scenes.model``), world frame z up, lengths in mm:

* ``box``: :class:`Box` (``size_mm``, ``medium``, ``walls[name]`` -> :class:`Wall` with
  ``kind`` black/rgb/image/layout, ``origin``, ``u_axis``, ``v_axis``, ``size_mm``,
  ``inward_normal``, ``rgb``, ``image``, ``scale``) or None;
* ``texture``: :class:`TexturePlacement` (``layout``: a
  :class:`crystalbox.scenes.texture.TextureLayout`; ``to_world(u, v)``,
  ``from_world(points)``, ``cell_centers_world()``, ``outer_corners_world()``) or None;
* ``crystals``: :class:`Crystal` (``material``, ``medium`` -- a
  :class:`crystalbox.optics.Medium` with world axes --, ``mesh()`` ->
  ``(vertices[N,3], faces[M,3], face_id[M])``, ``face_names``, ``planes()`` ->
  ``(normals, offsets)`` for convex solids, ``convex``);
* ``plates``: :class:`Plate` (``layers`` of :class:`Layer` with ``medium``,
  ``thickness_mm``, ``z_range_mm``; ``coherent``, ``edges``, ``pose``, ``normal``,
  ``mesh()``, ``interfaces_z_mm()``, ``without_isotropic_layers()``);
* ``filters`` (:class:`Filter` with ``holes``, ``mesh()``), ``screens``
  (:class:`Screen`), ``polarizers`` (:class:`Polarizer`, ``transmission_axis``),
  ``lamps`` (:class:`Lamp`);
* ``camera``: :class:`PinholeCamera` (the paper's sw, sh, zn, R, M x N),
  :class:`ThinLensCamera`, :class:`OpenCVCamera` (fx, fy, cx, cy, distortion) -- each
  with ``pose`` (:class:`CameraPose`, OpenCV convention) and ``to_camera()`` (a
  :class:`crystalbox.camera.Camera`) --,
  :class:`ConoscopeCamera` (``pixel_directions()``: sin theta = NA r / r_max) or
  :class:`ScreenCamera` (irradiance on a named screen);
* ``render``: :class:`RenderSettings` (``depth``, ``spp``, ``seed``, ``spectral``:
  :class:`Spectral` fixed wavelengths or continuous range);
* ``effects_force`` (the scene's overrides), ``sha256`` (of the file's text), ``path``.

Geometry helpers are in :mod:`crystalbox.scenes.geometry` (convex polyhedra from planes
or vertices, the calcite cleavage rhomb, PLY/OBJ). The section-3 numerical tests as data:
:func:`crystalbox.scenes.numerical.load_numerical_tests`.
"""
from .effects import EFFECTS, Effect, EffectSet, analyze, parse_force
from .loader import bundled_scenes, load_scene, loads_scene
from .model import (Box, Camera, CameraPose, ConoscopeCamera, Crystal, Filter, Hole, Lamp,
                    Layer, OpenCVCamera, PinholeCamera, Plate, Polarizer, Pose, RenderSettings,
                    Scene, Screen, ScreenCamera, Spectral, TexturePlacement, ThinLensCamera,
                    Wall)


def to_mitsuba_xml(scene, out_xml):
    """Write ``scene`` as Mitsuba 3 XML (see :mod:`crystalbox.scenes.mitsuba_export`)."""
    from .mitsuba_export import to_mitsuba_xml as _export

    return _export(scene, out_xml)


__all__ = [
    "EFFECTS", "Effect", "EffectSet", "analyze", "parse_force", "bundled_scenes",
    "load_scene", "loads_scene", "to_mitsuba_xml", "Box", "Camera", "CameraPose",
    "ConoscopeCamera", "Crystal", "Filter", "Hole", "Lamp", "Layer", "OpenCVCamera",
    "PinholeCamera", "Plate", "Polarizer", "Pose", "RenderSettings", "Scene", "Screen",
    "ScreenCamera", "Spectral", "TexturePlacement", "ThinLensCamera", "Wall",
]
