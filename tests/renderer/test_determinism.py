"""Same seed -> same image; an interrupted render resumed from its checkpoint equals an
uninterrupted one; a different seed gives a different image (the seed is used)."""
from __future__ import annotations

import numpy as np

from renderer_scenes import small_bundled


def _small():
    rs, st, _, _ = small_bundled("calcite_box", 40, 36)
    return rs, st


def test_same_seed_same_image():
    from crystalbox.renderer.render import render

    rs, st = _small()
    a, _ = render(rs, st, spp=4, seed=7, pass_spp=2)
    b, _ = render(rs, st, spp=4, seed=7, pass_spp=2)
    c, _ = render(rs, st, spp=4, seed=8, pass_spp=2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_checkpoint_resume_equals_uninterrupted(tmp_path):
    from crystalbox.renderer.output import read_exr
    from crystalbox.renderer.render import render

    rs, st = _small()
    out = tmp_path / "img.exr"
    # stop after 2 of 4 passes (as an interruption would), keeping the checkpoint
    _, meta = render(rs, st, spp=8, seed=5, pass_spp=2, out=out, max_passes=2)
    assert meta["stop_reason"] == "max_passes" and not out.exists()
    assert (tmp_path / "img.exr.ckpt.npz").exists()
    resumed, meta2 = render(rs, st, spp=8, seed=5, pass_spp=2, out=out)
    assert meta2["resumed"] and meta2["spp"] == 8
    assert not (tmp_path / "img.exr.ckpt.npz").exists()
    whole, _ = render(rs, st, spp=8, seed=5, pass_spp=2)
    np.testing.assert_array_equal(resumed, whole)
    img, names, md = read_exr(out)
    assert names[:7] == ["R", "G", "B", "S0", "S1", "S2", "S3"]
    np.testing.assert_allclose(img, whole.astype(np.float32), rtol=0, atol=0)
    assert md["seed"] == 5 and md["spp"] == 8 and md["scene_hash"] == rs.digest()
    assert (tmp_path / "img.png").exists() and (tmp_path / "img.json").exists()


def test_checkpoint_of_another_render_is_ignored(tmp_path):
    from crystalbox.renderer.render import render

    rs, st = _small()
    out = tmp_path / "img.exr"
    render(rs, st, spp=8, seed=5, pass_spp=2, out=out, max_passes=1)
    _, meta = render(rs, st, spp=8, seed=6, pass_spp=2, out=out)  # another seed
    assert not meta["resumed"]
