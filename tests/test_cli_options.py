"""The command line's options: scenario-only options, choices and help, version, progress without a
terminal, file modes, and one-line errors for ordinary mistakes in evolve, evaluate and bench."""

from __future__ import annotations

import io
import os
import re
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rich.console import Console
from typer.testing import CliRunner

from mav.cli import app
from mav.evolver import cli as evolver_cli

runner = CliRunner()
DATA = Path(__file__).resolve().parents[1] / "src" / "mav" / "shared" / "data"
TINY = ["--generations", "3", "--validation-epochs", "10", "--validate-every", "1"]


def _one_line_error(args, *needles):
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    for n in needles:
        assert n in r.output, r.output
    return r.output


def test_options_that_do_not_apply_to_the_scenario_are_one_line_errors(tmp_path):
    _one_line_error(["evolve", "--target-speed", "0.5", "--out", str(tmp_path / "a")],
                    "--target-speed applies only to the evasive scenario", "static")
    _one_line_error(["evolve", "--scenario", "team", "--target-speed", "0.3", "--out", str(tmp_path / "b")],
                    "evasive", "team")
    cfg = tmp_path / "static.toml"
    cfg.write_text("[scenario]\ndetection_radius_gu = 50.0\n")
    _one_line_error(["evolve", "--config", str(cfg), "--out", str(tmp_path / "c")], "detection_radius_gu")
    cfg.write_text("[scenario]\nkind = 'evasive'\nteammate_radius_gu = 10.0\n")
    _one_line_error(["evolve", "--config", str(cfg), "--out", str(tmp_path / "d")], "teammate_radius_gu", "team")
    assert not any((tmp_path / n).exists() for n in "abcd")


def test_ordinary_mistakes_in_evolve_options_are_one_line_errors(tmp_path):
    out = ["--out", str(tmp_path / "run")]
    _one_line_error(["evolve", "--checkpoint-seconds", "soon", *out], "never")
    _one_line_error(["evolve", "--checkpoint-seconds", "nan", *out], "nan")
    _one_line_error(["evolve", "--population", "100000000", *out], "population")
    _one_line_error(["evolve", "--epochs", "1000000000", *out], "epochs")
    _one_line_error(["evolve", "--validation-epochs", "1000000000", *out], "validation_epochs")
    _one_line_error(["evolve", "--optimizer", "ga", "--init-range", "inf", *out], "finite")
    _one_line_error(["evolve", "--rrd", str(tmp_path / "missing" / "x.rrd"), *TINY, *out], "does not exist")
    _one_line_error(["evolve", "--rrd", str(tmp_path), *TINY, *out], "directory")
    assert not (tmp_path / "run").exists()


def test_checkpoint_seconds_never_is_written_and_resumes(tmp_path):
    run = tmp_path / "run"
    r = runner.invoke(app, ["evolve", *TINY, "--checkpoint-seconds", "never", "--quiet", "--out", str(run)])
    assert r.exit_code == 0, r.output
    assert '"checkpoint_every_seconds": "never"' in (run / "config.json").read_text()
    assert runner.invoke(app, ["evaluate", str(run)]).exit_code == 0
    r = runner.invoke(app, ["evolve", "--resume", str(run), "--generations", "5", "--quiet"])
    assert r.exit_code == 0, r.output


def test_help_lists_choices_in_panels_without_typer_type_noise():
    r = runner.invoke(app, ["evolve", "--help"], env={"COLUMNS": "120"}, terminal_width=120)
    assert r.exit_code == 0
    text = r.output
    assert "static|evasive|team" in text and "discrete|continuous" in text
    panels = [m for m in re.findall(r"╭─ (\w+) ", text) if m != "Options"]
    assert panels == ["Architecture", "Scenario", "Optimiser", "Run", "Output"], panels
    for cmd in ("evolve", "evaluate", "bench", "view", "record", "sweep", "report"):
        h = runner.invoke(app, [cmd, "--help"], terminal_width=120).output
        for noise in ("<bool>", "{file}", "<list["):
            assert noise not in h, f"{cmd}: {noise}\n{h}"


def _commands(cmd, path=()):
    """Every command of the typer tree, as (argv prefix, click command), the root first."""
    yield list(path), cmd
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from _commands(sub, (*path, name))


def test_every_help_text_of_every_command_survives_rich_markup():
    """Each option's and argument's help, and each paragraph of each command's description, shows
    in its --help word for word: rich takes ``[word]`` for a markup tag and swallows it unless it
    is escaped (``\\[optimizer]`` shows as ``[optimizer]``)."""
    import typer

    checked = brackets = 0
    for path, cmd in _commands(typer.main.get_command(app)):
        out = runner.invoke(app, [*path, "--help"], terminal_width=200, env={"COLUMNS": "200"}).output
        shown = re.sub(r"[\s│]+", " ", out)  # the text without rich's line breaks and panel borders
        texts = [getattr(p, "help", None) for p in cmd.params] + (cmd.help or "").split("\n\n")
        for text in filter(None, texts):
            want = re.sub(r"\s+", " ", text.replace("\\[", "[")).strip()
            assert want in shown, f"mav {' '.join(path)} --help lost part of: {want!r}\n{out}"
            checked += 1
            brackets += want.count("[")
    assert checked > 80 and brackets >= 2, (checked, brackets)


def test_version_completion_and_python_dash_m():
    from mav import __version__

    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.output.strip() == f"mav {__version__}"
    assert "--install-completion" in runner.invoke(app, ["--help"]).output
    p = subprocess.run([sys.executable, "-m", "mav", "--version"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == f"mav {__version__}", p.stderr
    import mav

    assert (Path(mav.__file__).parent / "py.typed").exists()


def test_without_a_terminal_evolve_prints_plain_progress_lines(tmp_path, monkeypatch):
    mav = shutil.which("mav")
    assert mav
    log = tmp_path / "log"
    with log.open("w") as f:  # mav evolve ... > log 2>&1
        p = subprocess.run([mav, "evolve", "--generations", "30", "--validation-epochs", "10",
                            "--out", str(tmp_path / "run")], stdout=f, stderr=subprocess.STDOUT, timeout=300)
    assert p.returncode == 0, log.read_text()
    text = log.read_text()
    assert re.search(r"^gen 30/30 +best .* hits\) +champion .* left$", text, re.M), text
    monkeypatch.setattr(evolver_cli, "PLAIN_PROGRESS_SECONDS", 0.0)
    r = runner.invoke(app, ["evolve", *TINY, "--out", str(tmp_path / "run2")])
    assert r.exit_code == 0, r.output
    assert [int(n) for n in re.findall(r"^gen (\d+)/3 ", r.output, re.M)] == [1, 2, 3], r.output


@pytest.mark.parametrize("width", [80, 100])
def test_the_progress_bar_shows_the_time_left_at_80_columns(width):
    bar = evolver_cli._progress_bar(300, False, Console(file=io.StringIO()))
    task = bar.add_task("evolve", total=300, best="1234.5", succ="3/4", champ="12.5%",
                        rate="12.3 gen/s, 1.23M steps/s")
    bar.update(task, completed=37)
    c = Console(width=width, record=True, force_terminal=True, file=io.StringIO())
    c.print(bar.make_tasks_table(bar.tasks))
    line = c.export_text()
    assert "gen 37/300" in line and re.search(r"-:--:--|\d+:\d\d:\d\d", line), line


def _progress(g: int, seconds: float, steps: int = 100_000):
    from mav.evolver.run import Progress

    return Progress(g, 300, 1000.0, 4, None, steps, seconds, seconds, False)


class _CompileClock:
    """A stand-in for ``CompileNotice.compiled_s``: compile seconds so far, advanced by the test."""

    def __init__(self) -> None:
        self.s = 0.0

    def __call__(self) -> float:
        return self.s


@pytest.mark.parametrize("listening", [True, False])
def test_progress_rates_and_time_left_leave_out_the_compile(listening):
    """A cold first generation (300 s, 299 s of it compiling), then 20 generations/s: the rate and the
    time left read 20 gen/s from generation 1 on, with or without the compile listener (the process's
    first generation is not counted); a compile in a later generation (a city's validation) is taken
    out of that generation's time."""
    clock = _CompileClock()
    rates = evolver_cli._Rates(clock if listening else (lambda: 0.0))
    assert rates.text() == "-" and rates.seconds_left(299) == "-:--:--"
    clock.s += 299.0
    rates.add(_progress(0, 300.0))
    assert rates.text() == "-" and rates.seconds_left(299) == "-:--:--"
    for g in range(1, 25):
        rates.add(_progress(g, 0.05))
    assert rates.text() == "20.0 gen/s, 2.00M steps/s"
    assert rates.seconds_left(200) == "0:00:10"
    clock.s += 39.95  # generation 25 validates in a city: a new path compiles
    rates.add(_progress(25, 40.0))
    if listening:
        assert rates.text() == "20.0 gen/s, 2.00M steps/s" and rates.seconds_left(200) == "0:00:10"
    assert rates.seconds_left(0) == "0:00:00"


def test_after_a_resume_the_first_generation_of_the_process_is_not_counted():
    """Resumed at generation 150: that generation loads the kernel (4 s here) and is left out."""
    rates = evolver_cli._Rates()
    rates.add(_progress(150, 4.0))
    for g in range(151, 161):
        rates.add(_progress(g, 0.1))
    assert rates.text() == "10.0 gen/s, 1.00M steps/s" and rates.seconds_left(140) == "0:00:14"


def test_the_compile_notice_counts_the_seconds_spent_compiling():
    """``CompileNotice.compiled_s``, what the rates subtract: outermost compiles only, any function."""
    import numba
    from numba.core import event

    from mav.shared.warm import CompileNotice

    notice = CompileNotice(lambda line: None, after=30.0)

    @numba.njit
    def outer(x):
        return inner(x) + 1

    @numba.njit
    def inner(x):
        return x * 2

    with event.install_listener("numba:compile", notice):
        t0 = time.perf_counter()
        outer(3)
        took = time.perf_counter() - t0
        before = notice.compiled_s
        outer(4)  # compiled: no compile
    assert 0 < before <= took and notice.compiled_s == before


def _main(monkeypatch, capsys, *args: str) -> tuple[int, str]:
    """``mav ARGS`` through the console entry point (with its compile and wait listeners): the exit
    code and what went to stderr."""
    from mav.cli import main

    monkeypatch.setattr(sys, "argv", ["mav", *args])
    try:
        main()
        code = 0
    except SystemExit as e:
        code = e.code or 0
    return code, capsys.readouterr().err


def _slowed(monkeypatch, module, name: str, seconds: float) -> None:
    real = getattr(module, name)

    def slow(*args, **kwargs):
        time.sleep(seconds)
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, slow)


def test_a_long_evaluation_and_a_long_validation_say_what_they_are(monkeypatch, capsys, tmp_path):
    """mav evaluate and mav evolve print one line when the evaluation or the champion's validation
    lasts past the threshold (a fake slow kernel call here, the threshold lowered); none under --quiet."""
    import mav.evolver.run as run
    import mav.shared.evaluate as evaluate
    from mav.shared import waits

    monkeypatch.setattr(waits, "AFTER_S", 0.05)
    monkeypatch.setattr(evolver_cli.NOTICE, "enabled", True)
    _slowed(monkeypatch, evaluate, "evaluate", 0.4)
    champion = Path(__file__).resolve().parents[1] / "saved_individuals" / "static_arch5.json"
    code, err = _main(monkeypatch, capsys, "evaluate", str(champion), "--epochs", "5")
    assert code == 0 and "evaluating on 5 fresh epochs (seed 0) ...\n" in err, err
    _slowed(monkeypatch, run, "simulate", 0.2)
    tiny = ["--generations", "1", "--validation-epochs", "10", "--population", "4"]
    code, err = _main(monkeypatch, capsys, "evolve", *tiny, "--out", str(tmp_path / "a"))
    assert code == 0 and "validating generation 0's best on 10 epochs ...\n" in err, err
    code, err = _main(monkeypatch, capsys, "evolve", *tiny, "--quiet", "--out", str(tmp_path / "b"))
    assert code == 0 and "validating" not in err, err


def test_a_slow_dask_start_says_what_it_waits_for(monkeypatch, capsys, tmp_path):
    """mav sweep says it is connecting to (or starting) the Dask cluster when that takes long (a fake
    scheduler that answers after 0.4 s and refuses here); not under --quiet."""
    import distributed

    from mav.shared import waits

    monkeypatch.setattr(waits, "AFTER_S", 0.05)
    monkeypatch.setattr(evolver_cli.NOTICE, "enabled", True)

    def refusing_client(*args, **kwargs):
        time.sleep(0.4)
        raise OSError("connection refused")

    monkeypatch.setattr(distributed, "Client", refusing_client)
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [1]\nseeds = 1\n')
    for quiet in (False, True):
        args = ["sweep", str(study), "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / f"o{quiet}")]
        code, err = _main(monkeypatch, capsys, *args, *(["--quiet"] if quiet else []))
        assert code == 2 and "cannot connect to the scheduler" in err, err
        assert ("connecting to the Dask scheduler tcp://127.0.0.1:9 ...\n" in err) is not quiet, err


def test_what_a_dask_start_waits_for_in_words():
    from mav.studies.cli import _starting

    assert _starting(None, None, 2, 1) == "starting the Dask cluster (2 local workers)"
    assert _starting(None, "slurm", None, 3) == "starting a Dask scheduler for 3 SLURM jobs"
    assert _starting("tcp://h:8786", None, None, 1) == "connecting to the Dask scheduler tcp://h:8786"


def test_with_umask_022_run_files_are_0644(tmp_path):
    mav = shutil.which("mav")
    run = tmp_path / "run"
    p = subprocess.run(["sh", "-c", f'umask 022 && exec "{mav}" evolve --generations 3 --validation-epochs 10 '
                        f'--quiet --out "{run}"'], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    files = [run / "champion.json", run / "config.json", run / "history.csv", run / "checkpoint.json",
             *sorted((run / "bests").iterdir())]
    modes = {f.name: oct(stat.S_IMODE(os.stat(f).st_mode)) for f in files}
    assert set(modes.values()) == {"0o644"}, modes


def test_evaluate_says_what_a_directory_is_not_and_checks_its_options(tmp_path):
    (tmp_path / "runs").mkdir()
    _one_line_error(["evaluate", str(tmp_path / "runs")], "neither an individual file nor a run directory")
    champ = str(DATA / "evolved_static_arch5.json")
    _one_line_error(["evaluate", champ, "--seed", "-1"], "--seed")
    _one_line_error(["evaluate", champ, "--epochs", "1000000000"], "--epochs")
    _one_line_error(["evaluate", champ, "--epochs", "0"], "--epochs")


def test_evaluate_explains_the_team_endings():
    r = runner.invoke(app, ["evaluate", str(DATA / "evolved_team_arch1.json"), "--epochs", "5"])
    assert r.exit_code == 0, r.output
    assert "MAV endings:" in r.output and "teammates still flying when the epoch ended" in r.output


def test_bench_checks_its_options_and_says_up_front_how_long_it_takes():
    _one_line_error(["bench", "--generations", "0"], "--generations")
    _one_line_error(["bench", "--generations", "1000000000"], "--generations")
    _one_line_error(["bench", "--scenarios", "orbit"], "orbit")
    from mav.evolver.bench import run_bench

    lines: list[str] = []
    report = run_bench(generations=5, scenarios=["static", "perturbed"], log=lines.append)
    assert "about" in lines[0] and "4 cases" in lines[0], lines[0]
    # every perturbation on (docs/model.md §14): its time per agent-step beside the static target's
    assert report["cases"]["perturbed/evolved"]["scenario"] == "static"
    assert report["cost_per_agent_step_vs_static"]["perturbed/evolved"] > 0
    assert any(ln.startswith("perturbed/evolved: ") and "static's time per agent-step" in ln for ln in lines)
    assert sum("agent-steps/s" in ln for ln in lines) >= 2, lines
    six = report["six_dof"]  # mav transfer's flight, on one core (docs/model.md §13)
    assert six["epochs"] == 4 and six["epochs_per_cpu_s"] > 0 and six["simulated_s_per_cpu_s"] > 10
    assert any(ln.startswith("6-DoF (JSBSim)") for ln in lines), lines
