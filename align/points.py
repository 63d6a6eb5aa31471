"""Hand-given points (``crystalbox align --points clicked.json``).

Format (JSON)::

    {
      "points": [
        {"name": "box.011", "pixel": [u, v]},
        {"name": "grid.3.4", "pixel": [u, v]},
        {"world_mm": [x, y, z], "pixel": [u, v], "name": "crystal tip"}
      ],
      "replace_detected": false
    }

- ``pixel``: OpenCV pixel coordinates in the photo as decoded at full resolution: the
  centre of the top-left pixel is ``(0, 0)``, ``u`` to the right, ``v`` down.
- ``name``: a feature of the scene (``grid.R.C`` cell-grid corner of row line ``R`` and
  column line ``C``, ``texture.K`` outer border corner ``K`` = 0..3 in the layout's order,
  ``box.XYZ`` box corner, each of ``X, Y, Z`` 0 for the low and 1 for the high end of
  that world axis): its world position comes from the scene; a detected point of that
  name is replaced.  With ``world_mm`` (millimetres, the scene's world frame) any point
  may be given, named or not.
- ``replace_detected``: ``true`` uses only the hand-given points (at least 6, or 4 on the
  floor plane), e.g. when the automatic detection fails.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import UserError
from .model import AlignModel


def load_points(path, model: AlignModel) -> tuple[list, bool]:
    """``([(name or None, world (3,), pixel (2,)), ...], replace_detected)``."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise UserError("the points file does not exist", file=where)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise UserError(f"not valid JSON: {exc.msg}", file=where, line=exc.lineno) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("points"), list):
        raise UserError('expected an object {"points": [...]} (see crystalbox align --help)',
                        file=where, field="points")
    unknown = sorted(set(doc) - {"points", "replace_detected", "comment"})
    if unknown:
        raise UserError("unknown key; expected points, replace_detected, comment",
                        file=where, field=unknown[0])
    replace = doc.get("replace_detected", False)
    if not isinstance(replace, bool):
        raise UserError(f"expected true or false, got {replace!r}", file=where,
                        field="replace_detected")
    named = model.points(include_box=True)
    out = []
    for k, p in enumerate(doc["points"]):
        fld = f"points[{k}]"
        if not isinstance(p, dict):
            raise UserError("expected an object with pixel and name and/or world_mm",
                            file=where, field=fld)
        extra = sorted(set(p) - {"name", "pixel", "world_mm", "comment"})
        if extra:
            raise UserError("unknown key; expected name, pixel, world_mm, comment",
                            file=where, field=f"{fld}.{extra[0]}")
        px = _vec(p.get("pixel"), 2, where, f"{fld}.pixel", "[u, v] in pixels")
        name = p.get("name")
        if name is not None and not isinstance(name, str):
            raise UserError(f"expected a string, got {name!r}", file=where, field=f"{fld}.name")
        if "world_mm" in p:
            world = _vec(p["world_mm"], 3, where, f"{fld}.world_mm", "[x, y, z] in mm")
        elif name in named:
            world = named[name]
        elif name is None:
            raise UserError("give a feature name or world_mm", file=where, field=fld)
        else:
            raise UserError(f"unknown feature name {name!r}; expected grid.R.C (R 0.."
                            f"{model.cells[1]}, C 0..{model.cells[0]}), texture.0..3 or box.XYZ "
                            "(X, Y, Z each 0 or 1), or give world_mm", file=where,
                            field=f"{fld}.name")
        out.append((name, world, px))
    if replace and len(out) < 4:
        raise UserError(f"replace_detected needs at least 4 points, {len(out)} given",
                        file=where, field="points")
    return out, replace


def _vec(v, n, where, fld, what):
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (n,) or not np.isfinite(a).all():
        raise UserError(f"expected {what}, got {v!r}", file=where, field=fld)
    return a
