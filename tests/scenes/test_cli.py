"""The scene verbs: one line and exit 2 on a bad scene, never a traceback."""
import json
import subprocess
import sys

import pytest

import crystalbox  # noqa: F401
from crystalbox.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "crystalbox", *args], capture_output=True,
                          text=True, timeout=120)


def test_info_json(capsys):
    assert main(["scene", "info", "calcite_box", "--json", "--force", "dispersion=off"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scene"]["name"] == "calcite_box"
    assert doc["effects"]["birefringence"]["on"] is True
    assert doc["effects"]["dispersion"]["approximation"] is True


def test_info_text_and_check(capsys):
    assert main(["scene", "info", "conoscopy_biaxial"]) == 0
    out = capsys.readouterr().out
    assert "interference" in out and "polarizer" in out
    assert main(["scene", "check", "conical_refraction"]) == 0


@pytest.mark.parametrize("content, needle", [
    ('format = "crystalbox-scene/1"\n[scene\n', ":2: invalid TOML"),
    ('format = "crystalbox-scene/1"\n[scene]\nname = "x"\n', "field 'camera'"),
])
def test_bad_scene_one_line_no_traceback(tmp_path, content, needle):
    p = tmp_path / "bad.toml"
    p.write_text(content)
    for verb in (["scene", "check"], ["scene", "info"], ["export-mitsuba"]):
        extra = ["-o", str(tmp_path / "x.xml")] if verb == ["export-mitsuba"] else []
        r = run(*verb, str(p), *extra)
        assert r.returncode == 2
        assert "Traceback" not in r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and str(p) in lines[0]


def test_bad_force_option():
    r = run("scene", "info", "calcite_box", "--force", "magic=on")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
