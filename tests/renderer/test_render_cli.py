"""`crystalbox render` from the command line: a small render end to end, and errors for people."""
from __future__ import annotations

import json

import numpy as np

import crystalbox  # noqa: F401


def test_render_command_writes_exr_png_json(tmp_path, capsys):
    from crystalbox.cli import main
    from crystalbox.renderer.output import read_exr

    out = tmp_path / "calcite.exr"
    rc = main(["render", "calcite_box", "-o", str(out), "--spp", "2", "--resolution", "48x44",
               "--seed", "3", "--quiet"])
    assert rc == 0
    img, names, meta = read_exr(out)
    assert img.shape == (44, 48, 7) and names == ["R", "G", "B", "S0", "S1", "S2", "S3"]
    assert np.isfinite(img).all() and img[..., 3].mean() > 0
    side = json.loads(out.with_suffix(".json").read_text())
    assert side == meta and meta["seed"] == 3 and meta["spp"] == 2
    assert meta["effects"]["birefringence"]["on"] and "crystalbox_version" in meta
    assert out.with_suffix(".png").stat().st_size > 0
    assert not (tmp_path / "calcite.exr.ckpt.npz").exists()


def test_unsupported_scene_objects_are_named(tmp_path, capsys):
    from crystalbox.cli import main

    rc = main(["render", "conoscopy_calcite", "-o", str(tmp_path / "x.exr")])
    err = capsys.readouterr().err
    assert rc == 2 and "plates" in err and "Traceback" not in err
    assert not (tmp_path / "x.exr").exists()


def test_bad_resolution_and_output(tmp_path, capsys):
    import pytest

    from crystalbox.cli import main

    with pytest.raises(SystemExit):
        main(["render", "calcite_box", "-o", str(tmp_path / "x.exr"), "--resolution", "48by44"])
    rc = main(["render", "calcite_box", "-o", str(tmp_path / "x.png")])
    assert rc == 2 and ".exr" in capsys.readouterr().err
