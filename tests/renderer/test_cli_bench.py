"""`crystalbox render` on a screen-camera scene runs the forward light tracer (section 4.1 bench)."""
import json

import numpy as np

import crystalbox  # noqa: F401


def test_render_conical_refraction_scene(tmp_path):
    from crystalbox.cli import main
    from crystalbox.renderer.output import read_exr

    out = tmp_path / "cr.exr"
    assert main(["render", "conical_refraction", "-o", str(out), "--spp", "20",
                 "--resolution", "64x64"]) == 0
    img = read_exr(out)
    img = img[0] if isinstance(img, tuple) else img
    E = np.asarray(img)[..., 0] if np.asarray(img).ndim == 3 else np.asarray(img)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["renderer"] == "lighttrace" and meta["resolution"] == [64, 64]
    # a ring: the power centroid is off the pinhole axis (image centre) and the peak is not at it
    ys, xs = np.mgrid[0:64, 0:64]
    w = E / E.sum()
    cx, cy = (w * xs).sum(), (w * ys).sum()
    assert abs(cx - 31.5) > 3  # the ring is displaced from the pinhole axis (section 4.1)
    r = np.hypot(xs - cx, ys - cy)
    centre = E[r < 1.5].mean()
    ring = E[(r > 4) & (r < 12)].max()
    assert ring > 2 * centre
