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

    from crystalbox.paths import data_path

    # a plate seen by the box's pinhole camera: neither the tracer nor the thin-plate model
    # (conoscope cameras only) renders it
    text = (data_path("scenes") / "calcite_box.toml").read_text()
    plate = (data_path("scenes") / "conoscopy_calcite.toml").read_text()
    plate = plate[plate.index("[[plates]]"):plate.index("[[polarizers]]")]
    scene = tmp_path / "box_with_plate.toml"
    scene.write_text(text + "\n" + plate)
    rc = main(["render", str(scene), "-o", str(tmp_path / "x.exr")])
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


def _small_scene(tmp_path, spp=4):
    """calcite_box with a small [render] spp and depth, as a scene file of its own."""
    import re

    from crystalbox.paths import data_path

    text = data_path("scenes", "calcite_box.toml").read_text()
    text = re.sub(r"(?m)^spp = \d+", f"spp = {spp}", text)
    text = re.sub(r"(?m)^depth = \d+", "depth = 2", text)
    path = tmp_path / "small.toml"
    path.write_text(text)
    return path


def _significant(token: str) -> int:
    return len(token.replace(".", "").lstrip("0"))


def test_target_error_without_spp_renders_until_the_target(tmp_path, capsys):
    """The scene asks for 4 spp; --target-error alone goes past it, pass by pass, to the target;
    the log has one progress line per pass (stderr is not a terminal here), rounded, with an
    ETA, and "n/a" before two passes give an estimate."""
    import re

    from crystalbox.cli import main

    out = tmp_path / "t.exr"
    rc = main(["render", str(_small_scene(tmp_path)), "-o", str(out), "--resolution", "24x22",
               "--pass-spp", "4", "--target-error", "0.15", "--seed", "2"])
    assert rc == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["stop_reason"] == "target_error" and meta["spp"] > 4
    assert meta["estimated_relative_rmse"] <= 0.15 and meta["target_error"] == 0.15
    cap = capsys.readouterr()
    assert "\r" not in cap.err
    lines = [ln for ln in cap.err.splitlines() if ln.startswith("pass ")]
    assert len(lines) == meta["passes"]
    time = r"(?:\d+(?:\.\d)? s|\d+ min \d\d s|\d+ h \d\d min)"
    pat = re.compile(rf"pass (\d+)/(\d+)  (\d+) spp  {time}  [\d.e+-]+ M paths/s  "
                     rf"est\. rel\. RMSE (\S+)  ETA {time}$")
    errs = [pat.fullmatch(ln).group(4) for ln in lines]
    assert errs[0] == "n/a" and all(_significant(e) <= 3 for e in errs[1:]), errs
    assert int(pat.fullmatch(lines[-1]).group(2)) == 64 * 4 // 4  # the cap: 64 x the scene's spp
    wrote = cap.out.strip().splitlines()[-1]
    m = re.search(r"est\. rel\. RMSE (\S+)\)$", wrote)
    assert "stopped by the target error" in wrote and _significant(m.group(1)) <= 3, wrote


def test_a_limit_that_stops_before_the_target_says_so(tmp_path, capsys):
    from crystalbox.cli import main

    scene = str(_small_scene(tmp_path))
    for flags, limit in ((["--max-spp", "8"], "--max-spp"), (["--spp", "4"], "--spp")):
        out = tmp_path / "u.exr"
        rc = main(["render", scene, "-o", str(out), "--resolution", "16x15", "--pass-spp", "4",
                   "--target-error", "0.0001", "--quiet", *flags])
        assert rc == 0
        meta = json.loads(out.with_suffix(".json").read_text())
        assert meta["stop_reason"] == "spp" and meta["spp"] == int(flags[1])
        err = capsys.readouterr().err
        assert f"({limit}) stopped the render at {flags[1]} spp before --target-error" in err, err


def test_help_shows_defaults_and_an_example(capsys):
    import pytest

    from crystalbox.cli import main

    with pytest.raises(SystemExit):
        main(["render", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    text = text[text.index("options:"):]
    for flag in ("--depth", "--pass-spp", "--resolution", "--max-spp"):
        i = text.index(flag + " ")
        assert "default:" in text[i:i + 220], flag
    assert "examples: crystalbox render calcite_box -o" in text


def test_progress_rewrites_one_line_on_a_terminal_and_appends_in_a_log():
    import io

    from crystalbox.renderer.render import _Progress, eta_s, format_duration, format_error

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term, log = Terminal(), io.StringIO()
    for stream in (term, log):
        p = _Progress(stream, True)
        p.line("pass 1/2  long line")
        p.line("pass 2/2  short")
        p.end()
    assert term.getvalue() == "\rpass 1/2  long line\rpass 2/2  short    \n"
    assert log.getvalue() == "pass 1/2  long line\npass 2/2  short\n"
    assert format_error(0.052976039229820776) == "0.053" and format_error(float("inf")) == "n/a"
    assert format_error(None) == "n/a" and format_duration(200) == "3 min 20 s"
    # 4 of 10 passes at 2 s each: 12 s to the spp limit; the error 0.1 -> 0.05 needs 4x the
    # 16 spp, 64 spp = 16 passes of 4, beyond the limit; a time budget of 10 s leaves 5 s
    kw = dict(passes_done=4, n_passes=10, pass_spp=4, spp_done=16, s_per_pass=2.0, elapsed=5.0,
              err=0.1)
    assert eta_s(**kw) == 12.0
    assert eta_s(**kw, target_error=0.05) == 12.0
    # 16 (0.1 / 0.08)^2 = 25 spp: 7 passes of 4, 3 more
    assert eta_s(**kw, target_error=0.08) == 2.0 * 3
    assert eta_s(**kw, time_budget_s=10.0) == 5.0
