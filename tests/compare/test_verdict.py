"""compare's quality gates: the demo passes them; a photo of the white sheet, of noise or of
another scene fails them, exits 1 naming the gate, and says FAIL on the report's first line.

The gates' thresholds are compare.verdict's constants; what is tested is that the wrong inputs
-- whose wrongness is known from how they were made, not from compare -- are caught, and the
right one is not."""
import json

import numpy as np
import pytest

from crystalbox.cli import main


def _wrong_photo(kind: str, out, tmp_path):
    from crystalbox.calibrate.photo import read_linear, write_dng
    from crystalbox.calibrate.photo_scene import PhotoScene
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots

    if kind == "white sheet":
        return out / "photos" / "white.dng"
    ref = read_linear(out / "photos" / "crystal.dng", decode="superpixel")
    W, H = ref.full_size
    truth = json.loads((out / "photos" / "truth.json").read_text())
    if kind == "noise":
        cms = [(c["calibration_illuminant"], np.array(c["matrix"]))
               for c in truth["dng"]["color_matrices"]]
        m = np.random.default_rng(0).integers(512, 9000, size=(H, W)).astype(np.uint16)
        write_dng(tmp_path / "noise.dng", m, black_level=512, white_level=16383,
                  color_matrices=cms, as_shot_neutral=truth["dng"]["as_shot_neutral"])
        return tmp_path / "noise.dng"
    shots = simulate_shots(PhotoScene.default(W, H), seed=9, shots=("bare",),
                           settings=PhotoSettings(width=W, height=H, supersample=1))
    write_shots(shots, tmp_path / "other")
    return tmp_path / "other" / "bare.dng"


def _compare(out, photo, dest, *extra):
    return main(["compare", "--photo", str(photo), "--scene", str(out / "calibration" / "scene.toml"),
                 "--pose", str(out / "pose.json"), "--calibration", str(out / "calibration"),
                 "--spp", "2", "-o", str(dest), *extra])


def test_the_demo_passes_its_gates(demo_run):
    out, rec = demo_run
    assert rec["verdict"].startswith("PASS"), rec["verdict"]
    assert all(g["passed"] for g in rec["gates"]) and len(rec["gates"]) == 7
    saved = json.loads((out / "compare" / "metrics.json").read_text())
    assert saved["verdict"] == rec["verdict"]
    page = (out / "compare" / "report.html").read_text()
    body = page[page.index("<body>") + len("<body>"):].lstrip()
    assert body.startswith('<p id="verdict" class="pass">PASS')


@pytest.mark.parametrize("kind", ["white sheet", "noise", "another scene"])
def test_untrustworthy_comparisons_fail_their_gates(demo_run, tmp_path, capsys, kind):
    out, _ = demo_run
    photo = _wrong_photo(kind, out, tmp_path)
    rc = _compare(out, photo, tmp_path / "cmp")
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "not to be trusted" in err and "registration" in err
    rec = json.loads((tmp_path / "cmp" / "metrics.json").read_text())
    assert rec["verdict"].startswith("FAIL")
    assert not all(g["passed"] for g in rec["gates"])
    page = (tmp_path / "cmp" / "report.html").read_text()
    assert '<p id="verdict" class="fail">FAIL' in page
    # --allow-poor accepts it, and the record still says FAIL
    assert _compare(out, photo, tmp_path / "cmp2", "--allow-poor") == 0
    assert json.loads((tmp_path / "cmp2" / "metrics.json").read_text())["verdict"] == rec["verdict"]
