"""Verbs ``crystalbox scene info|check`` and ``crystalbox export-mitsuba``."""
from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("scene", help="inspect and check scene files",
                              description="Inspect and check crystalbox scene files (TOML).")
    sub = p.add_subparsers(dest="scene_command", metavar="ACTION")
    info = sub.add_parser("info", help="print a scene's content and its effect set with reasons",
                          description="Print what SCENE holds and which effects (dispersion, "
                                      "polarization, birefringence, ...) the renderer will "
                                      "simulate for it, each with its reason.",
                          epilog="example: crystalbox scene info calcite_box --force "
                                 "dispersion=off")
    info.add_argument("scene", help="scene file, or the name of a bundled scene")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.add_argument("--force", action="append", default=[], metavar="EFFECT=on|off",
                      help="force an effect on or off (repeatable)")
    info.set_defaults(func=_info)
    check = sub.add_parser("check", help="load a scene and report the first error, if any",
                           description="Load SCENE with every check the renderer makes and print "
                                       "'ok' or the first error (file, line, field); exit 0 "
                                       "or 2.",
                           epilog="example: crystalbox scene check my_scene.toml")
    check.add_argument("scene", help="scene file, or the name of a bundled scene")
    check.set_defaults(func=_check)
    lst = sub.add_parser("list", help="list the bundled scenes",
                         description="Print the names of the bundled scenes (data/scenes/*.toml); "
                                     "every command that takes a SCENE accepts such a name.",
                         epilog="example: crystalbox scene list")
    lst.set_defaults(func=_list)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    ex = subparsers.add_parser("export-mitsuba", help="write a scene as Mitsuba 3 XML",
                               description="Write a scene as a Mitsuba 3 XML scene (OUT.xml and "
                                           "OUT_files/ with its meshes and textures) that loads "
                                           "in every Mitsuba variant, RGB and spectral; prints "
                                           "a warning for every approximation.",
                               epilog="example:\n  crystalbox export-mitsuba calcite_box -o "
                                      "box.xml && mitsuba -m scalar_spectral -D spp=16 box.xml",
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    ex.add_argument("scene", help="scene file, or the name of a bundled scene")
    ex.add_argument("-o", "--output", required=True, help="the .xml file to write")
    ex.set_defaults(func=_export)


def _info(args) -> int:
    from .. import __version__
    from .effects import analyze, parse_force
    from .loader import load_scene

    force = parse_force(args.force)
    scene = load_scene(args.scene)
    eff = analyze(scene, force)
    if args.json:
        print(json.dumps({"crystalbox_version": __version__, "scene": summary(scene),
                          "effects": eff.to_dict()}, indent=2))
        return 0
    s = summary(scene)
    print(f"scene {s['name']}: {s['description']}")
    print(f"  file {s['path']} (sha256 {s['sha256'][:16]}...)")
    if s["source"]:
        print(f"  source: {s['source']}")
    for key in ("box", "texture", "crystals", "plates", "filters", "screens", "polarizers",
                "lamps", "camera", "render"):
        val = s.get(key)
        if not val:
            continue
        items = val if isinstance(val, list) else [val]
        for item in items:
            print(f"  {key}: {item}")
    print("effects:")
    for e in eff:
        flag = "on " if e.on else "off"
        print(f"  {e.name:<26} {flag} {e.reason}")
    for e in eff.approximations:
        print(f"warning: {e.name} is forced off although the scene has it (approximation)",
              file=sys.stderr)
    return 0


def _check(args) -> int:
    from .loader import load_scene

    scene = load_scene(args.scene)
    print(f"{scene.path}: ok ({len(scene.crystals)} crystals, {len(scene.plates)} plates, "
          f"camera {scene.camera.kind} {scene.camera.width_px}x{scene.camera.height_px})")
    return 0


def _list(args) -> int:
    from .loader import bundled_scenes

    for name in bundled_scenes():
        print(name)
    return 0


def _export(args) -> int:
    from .loader import load_scene
    from .mitsuba_export import to_mitsuba_xml

    scene = load_scene(args.scene)
    warnings = to_mitsuba_xml(scene, args.output)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {args.output}")
    return 0


def summary(scene) -> dict:
    """A JSON-able summary of a scene's content (for ``scene info``)."""
    def f(x):
        return [round(float(v), 6) for v in x]

    out = {"name": scene.name, "description": scene.description, "source": scene.source,
           "path": str(scene.path), "sha256": scene.sha256}
    if scene.box is not None:
        out["box"] = (f"{' x '.join(f'{v:g}' for v in scene.box.size_mm)} mm of "
                      f"{scene.box.medium.name}; walls: " + ", ".join(
                          f"{w.name}={w.kind}" for w in scene.box.walls.values()))
    if scene.texture is not None:
        L = scene.texture.layout
        out["texture"] = (f"{L.rows} x {L.cols} cells of {L.cell_mm:g} mm, border "
                          f"{L.border_cells} cells, {L.width_mm:g} x {L.height_mm:g} mm on the "
                          f"{scene.texture.wall} wall at {f(scene.texture.center_mm)}")
    out["crystals"] = []
    for c in scene.crystals:
        V, F, _ = c.mesh()
        axis = ""
        if c.material.kind == "uniaxial":
            axis = f", optic axis {f(c.medium.axes[2])}"
        elif c.material.kind == "biaxial":
            axis = f", principal axes {[f(a) for a in c.medium.axes]}"
        out["crystals"].append(f"{c.name}: {c.material.name} ({c.material.kind}), {c.shape_kind}"
                               f", {len(c.face_names)} faces, {len(F)} triangles{axis}")
    out["plates"] = [f"{p.name}: {p.thickness_mm:g} mm, " + " / ".join(
        f"{layer.name} {layer.material.name} {layer.thickness_mm * 1e3:g} um" for layer in p.layers)
        + (", coherent" if p.coherent else "") for p in scene.plates]
    out["filters"] = [f"{x.name}: h = {x.thickness_mm:g} mm, holes " + ", ".join(
        f"R = {h.radius_mm:g} mm at {list(h.center_mm)}" for h in x.holes) for x in scene.filters]
    out["screens"] = [f"{s.name}: {s.size_mm[0]:g} x {s.size_mm[1]:g} mm at "
                      f"{f(s.pose.translation)}" for s in scene.screens]
    out["polarizers"] = [f"{p.name}: {p.role} at {p.angle_deg:g} deg, axis "
                         f"{f(p.transmission_axis)}" for p in scene.polarizers]
    out["lamps"] = [f"{l.name}: {l.kind}, {l.spectrum}, {l.polarization}" for l in scene.lamps]
    cam = scene.camera
    desc = f"{cam.kind} {cam.width_px} x {cam.height_px}"
    if hasattr(cam, "to_camera"):
        desc += f", horizontal fov {cam.to_camera().fov_x_deg:.2f} deg"
    if getattr(cam, "pose", None) is not None:
        desc += f", at {f(cam.pose.origin)} looking along {f(cam.pose.forward)}"
    if cam.kind == "conoscope":
        desc += f", NA {cam.na:g}, axis {f(cam.axis)}"
    out["camera"] = desc
    sp = scene.render.spectral
    spec = (f"{len(sp.wavelengths_nm)} fixed wavelengths {sp.span_nm()[0]:g}-{sp.span_nm()[1]:g} nm"
            if sp.mode == "fixed" else f"continuous {sp.range_nm[0]:g}-{sp.range_nm[1]:g} nm")
    out["render"] = (f"depth {scene.render.depth}, {scene.render.spp} spp, seed "
                     f"{scene.render.seed}, {spec}")
    return out
