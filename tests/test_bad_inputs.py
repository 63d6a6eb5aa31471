"""One table of bad inputs for the command line: every row must exit non-zero with one message
that names the file, field or value, print no traceback, and leave what was in the output
folder byte for byte. Extend the table with a row per new refusal."""
import hashlib
import subprocess
import sys

import pytest

#: (argv with {out} for the output folder, a fragment the message must contain)
BAD = [
    (["render", "numerical_tests", "-o", "{out}/r.exr"], "numerical case set of `crystalbox verify`"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--pass-spp", "0"], "--pass-spp"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--spp", "0"], "--spp"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--depth", "-3"], "--depth"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--spectral-split", "0"], "--spectral-split"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--split-depth", "-1"], "--split-depth"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--split-threshold", "1"], "--split-threshold"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--sampler", "sobol"], "--sampler"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--target-error", "-0.1"], "--target-error"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--time-budget", "-5"], "--time-budget"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--time-budget", "nan"], "--time-budget"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--resolution", "0x10"], "--resolution"),
    (["render", "{out}", "-o", "{out}/r.exr"], "folder, not a scene file"),
    (["render", "{out}/none.toml", "-o", "{out}/r.exr"], "scene file not found"),
    (["render", "calcite_box", "-o", "{out}/r.png"], "--output"),
    (["render", "calcite_box", "-o", "/proc/r.exr"], "not writable"),
    (["render", "calcite_box", "-o", "{out}/missing/r.exr"], "does not exist"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--max-spp", "0"], "--max-spp"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--max-spp", "8"], "--max-spp"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--target-error", "0.1", "--spp", "8",
      "--max-spp", "16"], "--max-spp"),
    (["render", "calcite_box", "-o", "{out}"], "--output"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--spp", "4"],
     "--spp does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--max-spp", "64", "--time-budget", "5"],
     "--max-spp does not apply"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--pass-spp", "2"],
     "--pass-spp does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--target-error", "0.1"],
     "--target-error does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--time-budget", "5"],
     "--time-budget does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--seed", "3"],
     "--seed does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--no-resume"],
     "--no-resume does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--depth", "3"],
     "--depth does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--spectral", "continuous"],
     "--spectral does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--observer", "camera:Nikon 5100 (NPL)"],
     "--observer does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--no-polarization"],
     "--no-polarization does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--force", "dispersion=off"],
     "--force does not apply to a conoscope scene"),
    (["render", "conoscopy_calcite", "-o", "{out}/r.exr", "--dask", "local:1"],
     "--dask does not apply to a conoscope scene"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--resolution", "8x8", "--spp", "1",
      "--dask", "tcp://127.0.0.1:1"], "cannot reach a Dask scheduler at tcp://127.0.0.1:1"),
    (["render", "calcite_box", "-o", "{out}/r.exr", "--dask", "local:0"], "N >= 1"),
    (["demo", "--quick", "-o", "{out}"], "--force"),
    (["calibrate", "--white", "{out}/w.dng", "--bare", "{out}/b.dng", "--scene", "calcite_box",
      "-o", "{out}"], "--force"),
    (["calibrate", "--white", "{out}/w.dng", "--bare", "{out}/b.dng", "--scene", "calcite_box",
      "-o", "/proc/cal"], "not writable"),
    (["calibrate", "--white", "{out}/w.dng", "--bare", "{out}/b.dng", "--scene", "calcite_box",
      "-o", "{out}/cal"], "white sheet file does not exist"),
    (["calibrate", "--white", "{out}/r.exr", "--bare", "{out}/r.exr", "--scene", "calcite_box",
      "-o", "{out}/cal"], "r.exr"),
    (["calibrate", "--white", "{out}/w.dng", "--bare", "{out}/b.dng", "--scene", "calcite_box",
      "-o", "{out}/cal", "--px-per-mm", "0"], "--px-per-mm"),
    (["simulate-photo", "calcite_box", "-o", "{out}"], "--force"),
    (["simulate-photo", "calcite_box", "-o", "{out}/ph", "--set", "surroundings=garden"],
     "surroundings"),
    (["simulate-photo", "calcite_box", "-o", "{out}/ph", "--set", "exposure"], "--set"),
    (["align", "{out}/r.exr", "--scene", "calcite_box", "-o", "{out}/r.exr"], "--force"),
    (["align", "{out}/none.dng", "--scene", "calcite_box", "-o", "{out}/pose.json"],
     "does not exist"),
    (["align", "{out}/r.exr", "--scene", "calcite_box", "-o", "/proc/pose.json"],
     "not writable"),
    (["compare", "--photo", "{out}/r.exr", "--scene", "calcite_box", "-o", "{out}"], "--force"),
    (["compare", "--photo", "{out}/r.exr", "--scene", "calcite_box", "-o", "{out}/c",
      "--spp", "0"], "--spp"),
    (["demo", "--quick", "-o", "{out}/r.exr"], "not a folder"),
    (["verify", "--model", "sleep 1000", "--timeout", "0.5", "--startup-timeout", "0.5", "--json",
      "{out}/r.exr"], "never answered"),
    (["verify", "--model", "/nonexistent/model"], "cannot start"),
    (["verify", "--model", ""], "the model command is empty"),
    (["verify", "--timeout", "0"], "--timeout"),
    (["verify", "--timeout", "nan"], "--timeout"),
    (["verify", "--startup-timeout", "-1"], "--startup-timeout"),
    (["verify", "--max-seconds", "-1"], "--max-seconds"),
    (["verify", "--max-seconds", "inf"], "--max-seconds"),
    (["site", "add", "{out}/r.exr", "--algorithm", "a", "--version", "1", "--store", "{out}/s.sqlite"],
     "not valid JSON"),
    (["site", "add", "{out}/none.json", "--algorithm", "a", "--version", "1", "--store", "{out}/s.sqlite"],
     "results file does not exist"),
    (["site", "add", "{out}/r.exr", "--algorithm", " ", "--version", "1", "--store", "{out}/s.sqlite"],
     "--algorithm"),
    (["site", "add", "{out}/r.exr", "--algorithm", "a", "--version", "1", "--store", "{out}"], "--store"),
    (["site", "add", "{out}/r.exr", "--algorithm", "a", "--version", "1", "--store", "{out}/r.exr"],
     "not a crystalbox results store"),
    (["site", "add-test", "{out}/r.exr", "--expected", "{out}/r.exr", "--store", "{out}/s.sqlite"],
     "expected a scene file (.toml)"),
    (["site", "build", "-o", "{out}/r.exr", "--store", "{out}/s.sqlite"], "not a folder"),
    (["site", "build", "-o", "{out}", "--store", "{out}/s.sqlite"], "not a site crystalbox built"),
    (["site", "build", "-o", "{out}/site", "--adapters", "povray", "--store", "{out}/s.sqlite"],
     "unknown adapter 'povray'"),
    (["site", "build", "-o", "{out}/site", "--photos", "{out}/none", "--store", "{out}/s.sqlite"],
     "photos folder does not exist"),
    (["site", "build", "-o", "{out}/site", "--store", "{out}/r.exr"], "not a crystalbox results store"),
    (["site", "build", "-o", "{out}/site", "--store", "{out}/none/s.sqlite"], "the store's folder does not exist"),
]


def _snapshot(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.parametrize("argv,fragment", BAD, ids=[" ".join(a[2:] if a[0] == "render" else a)
                                                     for a, _ in BAD])
def test_bad_input_is_refused_cleanly(tmp_path, argv, fragment):
    (tmp_path / "r.exr").write_bytes(b"an earlier render")
    before = _snapshot(tmp_path)
    args = [a.replace("{out}", str(tmp_path)) for a in argv]
    p = subprocess.run([sys.executable, "-m", "crystalbox", *args], capture_output=True,
                       text=True, timeout=300, cwd=tmp_path)
    assert p.returncode != 0, p.stdout
    assert "Traceback" not in p.stderr, p.stderr
    assert fragment in p.stderr, p.stderr
    errors = [ln for ln in p.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1, p.stderr
    assert _snapshot(tmp_path) == before
