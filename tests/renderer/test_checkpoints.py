"""Checkpoints never lose work: one that cannot be read, or that a render with other settings
left, is renamed aside (and the warning names where it went); a resumed render reports the
path counts of the whole render; an output that cannot be written keeps the checkpoint, so
running again writes the image without tracing again."""
from __future__ import annotations

import numpy as np
import pytest

from renderer_scenes import small_bundled

# depth 2 cuts many paths at max_depth, so the truncation count is far from zero
W, H, DEPTH = 32, 29, 2


@pytest.fixture(scope="module")
def scene():
    rs, st, _, _ = small_bundled("calcite_box", W, H, depth=DEPTH)
    return rs, st


@pytest.fixture(scope="module")
def whole(scene):
    """The uninterrupted render: the truth a resumed one must reproduce."""
    from crystalbox.renderer.render import render

    rs, st = scene
    return render(rs, st, spp=8, seed=5, pass_spp=2)


def _aside(folder):
    """The checkpoints set aside in ``folder``."""
    return sorted(p.name for p in folder.iterdir()
                  if ".ckpt." in p.name and p.name != "img.exr.ckpt.npz")


def test_resumed_render_counts_the_paths_of_every_pass(scene, whole, tmp_path):
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    _, part = render(rs, st, spp=8, seed=5, pass_spp=2, out=out, max_passes=3)
    img, meta = render(rs, st, spp=8, seed=5, pass_spp=2, out=out)
    ref_img, ref = whole
    assert meta["resumed"] and meta["spp"] == 8
    np.testing.assert_array_equal(img, ref_img)
    # the first call traced 3 of the 4 passes: its counts are a real part of the whole
    assert 0 < part["paths_truncated_at_max_depth"] < ref["paths_truncated_at_max_depth"]
    for k in ("paths_truncated_at_max_depth", "paths_lost"):
        assert meta[k] == ref[k], k


def test_truncated_checkpoint_is_moved_aside_not_a_traceback(scene, whole, tmp_path, capsys):
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    ckpt = tmp_path / "img.exr.ckpt.npz"
    render(rs, st, spp=8, seed=5, pass_spp=2, out=out, max_passes=1)
    cut = ckpt.read_bytes()[: ckpt.stat().st_size // 2]
    ckpt.write_bytes(cut)
    capsys.readouterr()
    img, meta = render(rs, st, spp=8, seed=5, pass_spp=2, out=out)
    err = capsys.readouterr().err
    assert _aside(tmp_path) == ["img.exr.ckpt.unreadable.npz"]
    assert (tmp_path / "img.exr.ckpt.unreadable.npz").read_bytes() == cut
    assert "cannot be read" in err and "img.exr.ckpt.unreadable.npz" in err
    assert not meta["resumed"] and meta["checkpoint_set_aside"].endswith("unreadable.npz")
    np.testing.assert_array_equal(img, whole[0])


def test_checkpoint_of_other_settings_is_kept_under_another_name(scene, tmp_path, capsys):
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    ckpt = tmp_path / "img.exr.ckpt.npz"
    render(rs, st, spp=8, seed=5, pass_spp=2, out=out, max_passes=2)
    saved = ckpt.read_bytes()
    capsys.readouterr()
    _, meta = render(rs, st, spp=2, seed=6, pass_spp=2, out=out)  # another seed
    err = capsys.readouterr().err
    moved = _aside(tmp_path)
    assert len(moved) == 1 and moved[0] in err and "seed differ" in err and "4 spp" in err
    assert (tmp_path / moved[0]).read_bytes() == saved and not meta["resumed"]
    # renamed back, the 4 spp of the seed-5 render are resumed, not traced again
    (tmp_path / moved[0]).rename(ckpt)
    _, meta = render(rs, st, spp=4, seed=5, pass_spp=2, out=out)
    assert meta["resumed"] and meta["spp"] == 4 and meta["timings_s"]["trace_this_run"] == 0


def test_no_resume_moves_the_checkpoint_aside(scene, tmp_path, capsys):
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    render(rs, st, spp=4, seed=5, pass_spp=2, out=out, max_passes=1)
    saved = (tmp_path / "img.exr.ckpt.npz").read_bytes()
    render(rs, st, spp=2, seed=5, pass_spp=2, out=out, resume=False)
    moved = _aside(tmp_path)
    assert len(moved) == 1 and moved[0] in capsys.readouterr().err
    assert (tmp_path / moved[0]).read_bytes() == saved


def test_output_that_cannot_be_written_keeps_the_samples(scene, whole, tmp_path):
    from crystalbox.errors import UserError
    from crystalbox.renderer.output import read_exr
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    (tmp_path / "img.png").mkdir()  # the preview's name is taken: its rename fails
    with pytest.raises(UserError) as exc:
        render(rs, st, spp=8, seed=5, pass_spp=2, out=out)
    msg = str(exc.value)
    assert "img.png" in msg and "8 spp are kept in" in msg
    assert (tmp_path / "img.exr.ckpt.npz").is_file()
    (tmp_path / "img.png").rmdir()
    img, meta = render(rs, st, spp=8, seed=5, pass_spp=2, out=out)
    assert meta["resumed"] and meta["timings_s"]["trace_this_run"] == 0
    np.testing.assert_array_equal(img, whole[0])
    assert meta["paths_truncated_at_max_depth"] == whole[1]["paths_truncated_at_max_depth"]
    np.testing.assert_array_equal(read_exr(out)[0], whole[0].astype(np.float32))
    assert not (tmp_path / "img.exr.ckpt.npz").exists()


def test_checkpoint_that_cannot_be_written_does_not_stop_the_render(scene, whole, tmp_path,
                                                                     capsys):
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    (tmp_path / "img.exr.ckpt.npz").mkdir()
    img, _ = render(rs, st, spp=8, seed=5, pass_spp=2, out=out)
    err = capsys.readouterr().err
    assert err.count("without a checkpoint") == 1 and "img.exr.ckpt.npz" in err
    np.testing.assert_array_equal(img, whole[0])
    assert out.is_file() and (tmp_path / "img.exr.ckpt.npz").is_dir()
