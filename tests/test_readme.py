"""The README's promise: its set-up and command examples run as written, on a tiny budget."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def commands() -> list[str]:
    out = []
    for block in blocks("bash"):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("mav "):
                out.append(line)
    return out


def tiny_study(src: Path, dst: Path) -> None:
    """A copy of a study file with a tiny budget: one seed, 3 generations, 10 validation epochs."""
    text = (ROOT / src).read_text()
    text = re.sub(r"^generations = \d+", "generations = 3", text, flags=re.M)
    text = re.sub(r"^validation_epochs = \d+", "validation_epochs = 10", text, flags=re.M)
    text = re.sub(r"^seeds = .*$", "seeds = 1", text, flags=re.M)
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(text)


def tiny(cmd: str) -> str:
    """The same command on a tiny budget."""
    def shrink(m):  # 200 -> 4, 400 -> 8 (a resume extends the first), 1000 -> 8
        return f"--generations {min(8, max(3, int(m.group(1)) // 50))}"

    if " --generations " in cmd:
        cmd = re.sub(r"--generations (\d+)", shrink, cmd)
    if cmd.startswith("mav evolve"):
        if " --generations " not in cmd and "--resume" not in cmd:  # a resume keeps the run's budget
            cmd += " --generations 3"
        if "--resume" not in cmd:
            cmd += " --validation-epochs 10"
        cmd += " --quiet"
    if cmd.startswith("mav bench"):
        cmd += " --generations 2 --scenarios static"
    if cmd.startswith("mav view") and "--html" not in cmd:
        cmd += " --html replay.html"
    return cmd


def test_the_two_set_up_commands_and_ci():
    setup = [b.strip() for b in blocks("bash")[:2]]
    assert setup[0] == "python3 -m pip install -e . && mav evolve"
    assert setup[1] == 'python3 -m pip install -e ".[test]" && mav warm && python3 -m pytest -q -n auto --durations=30'
    assert setup[1] in (ROOT / ".ci" / "run").read_text()


def test_main_job_on_a_tiny_budget(tmp_path):
    mav = shutil.which("mav")
    assert mav, "the mav console script is not installed"
    r = subprocess.run([mav, "evolve", "--generations", "3", "--validation-epochs", "10"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    champ = tmp_path / "runs" / "static-arch5-seed0" / "champion.json"
    assert champ.exists()
    assert str(Path("runs") / "static-arch5-seed0" / "champion.json") in r.stdout
    assert "mav view" in r.stdout


@pytest.mark.slow
def test_every_readme_command_runs(tmp_path, monkeypatch):
    """Every ``mav ...`` line of the README, in order, on a tiny budget. In this process, through
    typer's ``CliRunner`` (a subprocess per command cost 2-4 s of interpreter start, numba import and
    cache load before any work); ``test_main_job_on_a_tiny_budget`` runs the console script itself."""
    from typer.testing import CliRunner

    from mav.cli import app

    monkeypatch.chdir(tmp_path)
    (tmp_path / "experiment.toml").write_text(blocks("toml")[0])
    cmds = commands()
    assert len(cmds) >= 8
    for cmd in cmds:
        t = tiny(cmd)
        if t.startswith("mav sweep"):
            study = shlex.split(t)[2]
            tiny_study(Path(study), tmp_path / study)
        r = CliRunner().invoke(app, shlex.split(t)[1:])
        assert r.exit_code == 0, f"{t}\n{r.output}\n{r.exception!r}"


def test_python_api_example(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = [b for b in blocks("python")][0].replace("generations=100", "generations=4, validation_epochs=10")
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "runs" / "api-demo" / "champion.json").exists()
    first = (tmp_path / "runs" / "api-demo" / "history.csv").read_text()
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # the snippet can be re-run as it stands
    assert (tmp_path / "runs" / "api-demo" / "history.csv").read_text() == first
    assert isinstance(namespace["run"].history[-1]["best_fitness"], float)


def test_saved_individuals_are_listed_and_load():
    from mav.shared.evaluate import evaluate_individual
    from mav.shared.individual import load_individual

    readme = (ROOT / "saved_individuals" / "README.md").read_text()
    files = sorted((ROOT / "saved_individuals").glob("*.json"))
    assert {f.name for f in files} >= {"static_arch1.json", "static_arch5.json", "static_arch11.json",
                                       "evasive_third_arch5.json", "team_arch1.json"}
    for f in files:
        ind = load_individual(f)
        assert f"`{f.name}`" in readme
        v = ind.validation
        assert f"{100 * v.success_rate:.1f}%" in readme  # the README states the stored figure
        assert evaluate_individual(ind).success_rate == v.success_rate  # which re-evaluates exactly


def test_the_readme_says_what_the_test_command_costs_and_what_ci_adds():
    """A newcomer reads how long the suite takes, that chromium is optional for the browser tests
    and how to install it, and exactly what `.ci/run` sets beyond the README's command."""
    setup = README[README.index("## Set-up"):README.index("## Commands")]
    assert re.search(r"takes about \d+ minutes", setup)
    assert "apt-get install -y chromium" in setup and "optional" in setup
    ci = (ROOT / ".ci" / "run").read_text()
    exported = set(re.findall(r"^export (\w+)=", ci, flags=re.M)) - {"DEBIAN_FRONTEND"}
    assert exported == {"MAV_REQUIRE_BROWSER", "NUMBA_CACHE_DIR"}
    for name in exported:
        assert f"`{name}" in setup, name
    assert "installs chromium when it is missing" in setup and "apt-get install" in ci
