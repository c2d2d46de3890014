"""Bad inputs to the config and individual loaders and to the evolve/evaluate/bench options.

Each case is one clean failure: exit status 2, no traceback, one ``error:`` line (or, for a value
typer itself cannot parse, typer's usage box), and no run directory left behind.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.cli import app

runner = CliRunner()
DATA = Path(__file__).resolve().parents[1] / "src" / "mav" / "shared" / "data"
STATIC = DATA / "evolved_static_arch5.json"

CONFIGS = [
    "generations = true", "generations = 1.5", "generations = '30'", "generations = 0", "generations = 1e9",
    "generations = 100000000000", "seed = -1", "seed = 1.0", "seed = 100000000000000000000", "epochs = 0",
    "epochs = 1000000000", "validation_epochs = 1000000000", "validation_epochs = inf", "validate_every = 0",
    "checkpoint_every_seconds = nan", "checkpoint_every_seconds = -1", "checkpoint_every_seconds = 'sometimes'",
    "checkpoint_every_generations = false", "unknown = 1", "scenario = 5", "ga = 'fast'", "architecture = []",
    "[scenario]\nkind = 'orbit'", "[scenario]\nkind = ['team']", "[scenario]\nyaw_roll_coupling = nan",
    "[scenario]\nyaw_roll_coupling = inf", "[scenario]\nyaw_roll_coupling = 1e9", "[scenario]\nsuccess_bonus = nan",
    "[scenario]\nhalf_success_bonus = inf", "[scenario]\nspeed_gu_per_step = 0", "[scenario]\nspeed_gu_per_step = inf",
    "[scenario]\nspeed_gu_per_step = 1e-9\nenergy_steps = 1000000000", "[scenario]\nenergy_steps = 1000000000000",
    "[scenario]\nenergy_steps = 2.5", "[scenario]\nmax_rotation_deg = 181", "[scenario]\ndeadband_deg = 90",
    "[scenario]\ntarget_radius_gu = inf", "[scenario]\ndetection_probability = 2", "[scenario]\nteam_size = 4",
    "[scenario]\nkind = 'evasive'\ntarget_speed_fraction = inf", "[scenario]\nkind = 'evasive'\ntarget_speed_fraction = nan",
    "[scenario]\ntarget_speed_fraction = 0.5", "[scenario]\nkind = 'evasive'\ndamage_duration_steps = 10",
    "[scenario.world]\nsize_x_gu = inf", "[scenario.world]\nsize_x_gu = 1e200", "[scenario.world]\nsize_y_gu = -5",
    "[scenario.world]\nsize_z_gu = 100", "[scenario.world.city]\ndensity = 2", "[scenario.world.city]\nrays = []",
    "[scenario.world.city]\nbuildings = [[0, 0, -1, 5, 5]]", "[scenario.world.city]\nbuildings = [[0, 0, 1000, 1500, 590]]",
    "[scenario.world.city]\nfile = '/nonexistent.json'", "[scenario.world.city]\nheight_min_gu = 300",
"[architecture]\nhidden = 1", "[architecture]\ninput = 'analog'",
    "[architecture]\nroll = true\npitch = false", "[architecture]\nhidden_units = 0", "[ga]\npopulation = 100000000",
    "[ga]\npopulation = 31", "[ga]\nelitism = 'yes'", "[ga]\nmutation_range = inf", "[ga]\ninit_range = 1e308",
    "[ga]\ninit_range = nan", "[ga]\nmutation_probability = 1.5", "not toml at all [", "x = [" * 2000,
    "[ga]\npopulation = 100000\nparents = 1\noffspring_per_parent = 1\nimmigrants = 99999\n"
    "[architecture]\nhidden = true\nmemory = true\nhidden_units = 256\n[scenario]\nenergy_steps = 10\n",
]


@pytest.mark.parametrize("text", CONFIGS)
def test_a_bad_config_file_is_one_clean_error(tmp_path, text):
    f = tmp_path / "exp.toml"
    f.write_text(text + "\n")
    _clean(["evolve", "--config", str(f), "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()


def _edits():
    doc = json.loads(STATIC.read_text())

    def edit(path, value):
        d = json.loads(json.dumps(doc))
        node = d
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = value
        return json.dumps(d)

    ex = ("experiment",)
    return {
        "gene string": edit(("genome", 0), "1.5"), "gene true": edit(("genome", 0), True),
        "gene null": edit(("genome", 0), None), "gene NaN": edit(("genome", 0), float("nan")),
        "gene inf": edit(("genome", 0), float("inf")), "genome short": edit(("genome",), [0.0]),
        "genome dict": edit(("genome",), {}), "arch number contradicts": edit(("architecture_number",), 17),
        "generation -1": edit(("generation",), -1), "fitness NaN": edit(("fitness",), float("nan")),
        "fitness string": edit(("fitness",), "high"), "successes float": edit(("successes",), 1.5),
        "version 3": edit(("version",), 3), "format other": edit(("format",), "other"),
        "scenario null field": edit((*ex, "scenario", "target_radius_gu"), None),
        "coupling NaN": edit((*ex, "scenario", "yaw_roll_coupling"), float("nan")),
        "energy 1e12": edit((*ex, "scenario", "energy_steps"), 10**12),
        "validation 1e9": edit((*ex, "validation_epochs"), 10**9),
        "population 1e8": edit((*ex, "optimizer" if "optimizer" in doc["experiment"] else "ga", "population"), 10**8),
        "checkpoint null": edit((*ex, "checkpoint_every_seconds"), None),
        "checkpoint NaN": edit((*ex, "checkpoint_every_seconds"), float("nan")),
        "kind list": edit((*ex, "scenario", "kind"), ["team"]),
        "validation NaN rate": edit(("validation", "success_rate"), float("nan")),
        "ci95 strings": edit(("validation", "ci95"), ["a", "b"]),
        "extra field": edit(("extra",), 1), "not JSON": "{", "empty": "", "a list": "[]",
        "deep": "[" * 100_000, "deep extra": json.dumps(doc)[:-1] + ', "x": ' + "[" * 100_000,
    }


EDITS = _edits()


@pytest.mark.parametrize("name", sorted(EDITS))
def test_a_bad_individual_file_is_one_clean_error(tmp_path, name):
    f = tmp_path / "ind.json"
    f.write_text(EDITS[name])
    _clean(["evaluate", str(f)])


OPTIONS = [
    ["evolve", "--arch", "0"], ["evolve", "--arch", "five"], ["evolve", "--scenario", "orbit"],
    ["evolve", "--input", "analog"], ["evolve", "--target-speed", "0.3"],
    ["evolve", "--scenario", "team", "--target-speed", "0.3"], ["evolve", "--population", "100000000"],
    ["evolve", "--epochs", "1000000000"], ["evolve", "--validation-epochs", "1000000000"],
    ["evolve", "--generations", "-1"], ["evolve", "--seed", "-1"], ["evolve", "--optimizer", "ga", "--mutation-range", "inf"],
    ["evolve", "--optimizer", "ga", "--init-range", "nan"], ["evolve", "--checkpoint-seconds", "soon"],
    ["evolve", "--checkpoint-seconds", "0"], ["evolve", "--threads", "0"], ["evolve", "--threads", "1000"],
    ["evolve", "--rrd", "/nonexistent-folder/x.rrd"], ["evolve", "--config", "/nonexistent.toml"],
    ["evolve", "--resume", "/nonexistent-run", "--arch", "3"], ["evolve", "--city-file", "/nonexistent.json"],
    ["evolve", "--city-density", "1.5"], ["evolve", "--city-seed", "-1"],
    ["bench", "--scenarios", "town"],
    ["evaluate", str(STATIC), "--epochs", "0"], ["evaluate", str(STATIC), "--epochs", "1000000000"],
    ["evaluate", str(STATIC), "--seed", "-1"], ["evaluate", str(STATIC), "--threads", "0"],
    ["evaluate", "/nonexistent.json"], ["evaluate", str(DATA)], ["evaluate", str(STATIC), "--epochs", "x"],
    ["bench", "--generations", "0"], ["bench", "--generations", "1000000000"], ["bench", "--scenarios", "orbit"],
    ["bench", "--generations", "many"],
]


@pytest.mark.parametrize("args", OPTIONS, ids=[" ".join(a[:1] + a[2:] if a[0] == "evaluate" else a) for a in OPTIONS])
def test_a_bad_option_is_one_clean_error(tmp_path, args):
    extra = ["--out", str(tmp_path / "run")] if args[0] == "evolve" and "--resume" not in args else []
    _clean([*args, *extra])
    assert not (tmp_path / "run").exists()


def _clean(args):
    r = runner.invoke(app, args)
    assert r.exit_code == 2, f"exit {r.exit_code}: {r.output}"
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    usage_box = lines and lines[0].startswith("Usage:")
    assert usage_box or (len(lines) == 1 and lines[0].startswith("error: ")), r.output


def _special(tmp_path: Path, kind: str, name: str, size: int = 0) -> Path:
    """A path of ``kind``: a FIFO (unblocked after a while by a writer, so that a reader that
    blocks on it fails the test instead of hanging it), /dev/zero, a directory, or a sparse file
    of ``size`` bytes (nothing is written: a size check must come before the read)."""
    import os
    import threading
    import time

    path = tmp_path / name
    if kind == "fifo":
        os.mkfifo(path)

        def unblock():
            time.sleep(8)
            try:  # ENXIO when no reader waits: the fifo was refused without opening it
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:
                return
            os.write(fd, b"{}")
            os.close(fd)

        threading.Thread(target=unblock, daemon=True).start()
    elif kind == "dev_zero":
        return Path("/dev/zero")
    elif kind == "directory":
        path.mkdir()
    else:
        with open(path, "wb") as f:
            f.truncate(size)
    return path


SPECIAL = [("fifo", "not a regular file (a FIFO)"), ("dev_zero", "not a regular file (a device)"),
           ("directory", "is a directory"), ("big", "larger than mav reads")]


@pytest.mark.parametrize("kind, words", SPECIAL, ids=[k for k, _ in SPECIAL])
@pytest.mark.parametrize("reader, big", [("--city-file", 5 * 2**20), ("--config", 17 * 2**20),
                                         ("evaluate", 1025 * 2**20), ("sweep", 17 * 2**20)])
def test_a_special_or_oversized_file_is_refused_in_one_line_before_it_is_read(tmp_path, kind, words, reader, big):
    """Audit defect 3: layout files, configs, individual files and study files must be regular
    files of a bounded size (mav.shared.files.MAX_*_BYTES); a FIFO never blocks, /dev/zero is not read."""
    path = _special(tmp_path, kind, {"--city-file": "c.json", "--config": "e.toml", "evaluate": "i.json",
                                     "sweep": "s.toml"}[reader], big)
    args = {"--city-file": ["evolve", "--city-file", str(path), "--out", str(tmp_path / "run")],
            "--config": ["evolve", "--config", str(path), "--out", str(tmp_path / "run")],
            "evaluate": ["evaluate", str(path)],
            "sweep": ["sweep", str(path), "--dry-run", "--out", str(tmp_path / "run")]}[reader]
    if kind == "directory" and reader == "evaluate":
        return  # a folder is a run directory there (its own error, in OPTIONS)
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and words in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "missing"])
def test_an_individual_file_naming_a_layout_file_without_its_buildings_is_one_line(tmp_path, kind):
    """An individual file carries its city (a champion replays without its layout file): a
    ``file`` without ``buildings`` is refused without touching the file it names."""
    d = json.loads(STATIC.with_name("evolved_city_arch5.json").read_text())
    city = d["experiment"]["scenario"]["world"]["city"]
    city.update(file=str(_special(tmp_path, kind, "lay.json") if kind != "missing" else tmp_path / "no.json"),
                buildings=None)
    f = tmp_path / "ind.json"
    f.write_text(json.dumps(d))
    for args in (["evaluate", str(f)], ["view", str(f), "--html", str(tmp_path / "v.html")]):
        r = runner.invoke(app, args)
        assert r.exit_code == 2 and "without its buildings" in r.output, r.output
    assert not (tmp_path / "v.html").exists()


@pytest.mark.parametrize("name", ["config.json", "checkpoint.json"])
def test_a_fifo_in_place_of_a_run_file_is_one_line_not_a_hang(tmp_path, name):
    """Run files (config, checkpoint, history) are read with the same regular-file check."""
    from mav.evolver.run import load_run_config
    from mav.shared.config import Experiment
    from mav.shared.errors import MavError
    from mav.studies.sweep import run_state

    exp = Experiment(generations=2)
    (tmp_path / "config.json").write_text(exp.model_dump_json())
    (tmp_path / name).unlink(missing_ok=True)
    _special(tmp_path, "fifo", name)
    if name == "config.json":
        with pytest.raises(MavError, match="not a regular file"):
            load_run_config(tmp_path)
    else:
        state, _, why = run_state(tmp_path, exp)
        assert state == "conflict" and "not a regular file" in why


@pytest.mark.parametrize("name", ["\x1b]0;pwned\x07x.json", "\x1b[2Jclear.json", "new\nline.json", "\u202eevil.json"])
def test_an_error_line_prints_a_file_name_with_its_control_characters_escaped(tmp_path, name):
    """Audit defect 13: a file name's terminal escapes set the window title or cleared the screen."""
    r = runner.invoke(app, ["evaluate", str(tmp_path / name)])
    _clean(["evaluate", str(tmp_path / name)])
    line = r.output.strip()
    assert line.isprintable() and "no such file" in line, repr(line)
    assert repr(name)[1:-1].replace("\\'", "'") in line, (line, name)


def test_one_line_keeps_printable_text_as_it_is():
    from mav.shared.errors import one_line

    assert one_line(ValueError("runs/café [x] «ok»: 1 error")) == "runs/café [x] «ok»: 1 error"
    assert one_line(ValueError("a\tb\r\nc\x00d")) == "a\\tb\\r\\nc\\x00d"
