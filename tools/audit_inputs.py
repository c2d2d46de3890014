"""The reliability audit as a command anyone can rerun: held-out inputs, each in its own process, classified.

    python3 tools/audit_inputs.py                          # the default 119 cases, no kill trials
    python3 tools/audit_inputs.py --only city,envs         # some areas, or case-id prefixes (--list shows them)
    python3 tools/audit_inputs.py --kills 2 --json a.json  # and 2 SIGKILL + --resume trials of each of 5 kinds
    python3 tools/audit_inputs.py --all                    # also the 106 extra held-out cases (225 in all)
    python3 tools/audit_inputs.py --keep /tmp/audit        # keep the scratch folder (fixtures, every case's folder)

How long. On 2 cores shared with other jobs (load 3-7), warm numba cache: ``--kills 2`` took 1,400 s
(23 min): about 4 min of kill trials, then 119 cases, of which the 4 hangs of the audit cost 90-120 s
each (their timeouts) and the rest 3-45 s each. ``--all`` adds about 12 minutes; every further kill
trial about 40 s per kind.

What it is. The reliability audit of mav 0.2.0 (issue 23; its report is not in the repository) tried 411 inputs that the
project's own fault suites do not contain and found 16 defects. This tool holds every reproduction
command of those 16 defects as a case (tagged with the defect's number and an area of the audit's
"By area" table), and for every area more held-out inputs of the same classes (other output paths,
special files, sizes, wrong types, env calls, damaged checkpoint values) and the audit's "what held
up" items (valid extremes, which must be *correct*).

How it runs. Small fixtures are built once (8-generation CMA-ES and OpenAI-ES runs, a 2-generation
study, copies of ``saved_individuals/``), then every case runs as its own process, one at a time:
``sys.executable -m mav ...`` for the command line, ``sys.executable -c ...`` for the Python API,
under an 8 GiB address-space limit (RLIMIT_AS) and a per-case timeout, with the case's own folder of a
scratch directory as its working directory (removed at the end unless ``--keep``). Evolutions use
tiny budgets (``--generations 2 --validation-epochs 5 --threads 1 --quiet``). Run it on a warm numba
cache (``mav warm``): a cold cache adds minutes of compiling to the first cases.

How to read it. Each case ends in one of the audit's classes:

- clean: refused in one ``error:`` line (or typer's usage box), non-zero exit, no traceback; for the
  API a ``MavError``/``EnvOptionError``, a gymnasium error, or a ``raise`` statement in mav's own code;
- correct: accepted and right (the case says what right is, and the tool checks it);
- lenient: accepted although arguably wrong, no harm found (also: a refusal the case's check finds
  wrong without harm, such as a refusal for good or an error line carrying raw terminal escapes);
- harm: the case's check finds a file replaced or deleted, raw HTML in a report, or a different result;
- traceback: a Python traceback, or an internal exception (numpy, ``int()``, csv, ...) escaping the API;
- hang: killed at the case's timeout.

The output is the totals by area (the audit's columns), then one line per case that is not clean or
correct (case id, defect, outcome, what it printed: the error or exception line, or the check's
finding), then the kill-trial table: for each kind (CMA-ES, OpenAI-ES, a staged run killed around
its stage switch, a city run, CMA-ES with ``restart_after = 3``) one uninterrupted reference run,
then N runs SIGKILLed after k history rows (k random) and resumed, compared on the history without
``wall_time_s``, the bytes of ``champion.json`` and the listing of ``bests/``; "tmp" counts the
temporary files present at the kill and after the resume. The exit status is 0 only when no case is
a traceback, a hang or a harm and every kill trial is identical, so the command can gate a release.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SI = ROOT / "saved_individuals"
CITY_FILE = ROOT / "src/mav/shared/data/cities/business_quarter.json"
MEMORY_LIMIT = 8 * 1024**3
FAST = ["--generations", "2", "--validation-epochs", "5", "--threads", "1", "--quiet"]
OUTCOMES = ("clean", "correct", "lenient", "harm", "traceback", "hang")
BAD = ("harm", "traceback", "hang")

AREAS = {  # short name -> the audit's "By area" row
    "optimizer": "optimizer settings (CMA-ES, OpenAI-ES, GA, restart_after, diagonal)",
    "stages": "[[stages]] and their rules",
    "city": "city: layout files and generated cities",
    "readings": "readings (roll_coupling ... distance_scale)",
    "individual": "individual files v1/v2, hand-edited",
    "checkpoint": "damaged checkpoints / run dirs (CMA-ES, OpenAI-ES, staged)",
    "study": "study files with odd grids",
    "report": "mav report on damaged study dirs",
    "envs": "Gymnasium envs",
    "team": "PettingZoo team env",
    "task": "mav.Task",
    "viewer": "viewer server and exports",
    "concurrency": "concurrency",
    "outputs": "outputs and interruptions",
    "security": "security (viewer GUI strings)",
}


# ---------------------------------------------------------------------------------------------- running


@dataclass
class Result:
    rc: int | None
    out: str
    seconds: float
    hung: bool = False


def _limit() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    os.setsid()


def _env() -> dict[str, str]:
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "mav-audit-numba"))
    env["COLUMNS"] = "100"
    env["NO_COLOR"] = "1"
    env["TERM"] = "dumb"
    return env


def run(argv: list[str], cwd: Path, timeout: float) -> Result:
    """One process under the memory limit, its own session (killed as a group at the timeout)."""
    t0 = time.monotonic()
    p = subprocess.Popen(argv, cwd=cwd, env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, preexec_fn=_limit)
    try:
        out, _ = p.communicate(timeout=timeout)
        return Result(p.returncode, out.decode("utf-8", "replace"), time.monotonic() - t0)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, _ = p.communicate()
        return Result(None, out.decode("utf-8", "replace"), time.monotonic() - t0, hung=True)


def mav(args: list[str], cwd: Path, timeout: float = 600) -> Result:
    return run([sys.executable, "-m", "mav", *args], cwd, timeout)


HARNESS = r'''
import linecache, os, sys, traceback
def verdict(outcome, note=""):
    print("@@verdict", outcome, note, flush=True)
def _case(code):
    try:
        exec(compile(code, "<case>", "exec"), {"verdict": verdict, "__name__": "__case__"})
    except SystemExit:
        raise
    except BaseException as e:
        from mav.shared.errors import MavError
        clean = isinstance(e, MavError)
        try:
            import gymnasium.error
            clean = clean or isinstance(e, gymnasium.error.Error)
        except ImportError:
            pass
        tb = e.__traceback__
        while tb.tb_next is not None:
            tb = tb.tb_next
        f = tb.tb_frame.f_code.co_filename
        import mav
        own = os.path.abspath(f).startswith(os.path.dirname(os.path.abspath(mav.__file__)))
        line = linecache.getline(f, tb.tb_lineno).strip()
        if clean or (own and line.startswith("raise")):
            print("error: " + type(e).__name__ + ": " + " ".join(str(e).split()), flush=True)
            sys.exit(2)
        traceback.print_exc()
        sys.exit(1)
'''


def api(code: str, cwd: Path, timeout: float) -> Result:
    src = HARNESS + f"\n_case({textwrap.dedent(code)!r})\n"
    return run([sys.executable, "-c", src], cwd, timeout)


# ---------------------------------------------------------------------------------------------- cases


@dataclass
class Ctx:
    """The scratch folder, the fixtures and a cache of reference results shared by cases."""

    scratch: Path
    fx: Path
    cache: dict = field(default_factory=dict)


Check = Callable[[Ctx, Path, Result, str], "tuple[str, str] | None"]


@dataclass
class Case:
    id: str
    area: str
    defect: int | None = None
    argv: list[str] | None = None       # mav's command line (``{fx}``, ``{si}``, ``{root}`` are filled in)
    code: str | None = None             # or Python code run through HARNESS
    setup: Callable[[Ctx, Path], None] | None = None
    check: Check | None = None          # (ctx, case dir, result, provisional outcome) -> (outcome, note) or None
    expect: str = "refuse"              # what an accepted case is without a check: refuse -> lenient, accept -> correct
    timeout: float = 600
    extra: bool = False                 # run only with --all


CASES: list[Case] = []
EXTRA = set("""
envs-vector-env-1e8 envs-champion-policy-batch-float envs-reset-epoch-none envs-reset-unknown-option
envs-reset-target-seed-string envs-vector-reset-seed-negative envs-step-before-reset envs-arch-string
envs-vector-num-envs-string envs-vector-kind-team envs-unknown-scenario-field envs-make-vec-3
envs-champion-policy-batch-0 envs-reset-starts-not-starts envs-render-mode-human envs-vector-num-envs-0
ind-version-true ind-version-99 ind-genome-null-gene ind-architecture-mismatch ind-foreign-field ind-format-other
ind-json-array ind-directory ind-dev-null ind-readings-bad-value ind-version-string ind-genome-string-gene
ind-no-experiment ind-truncated-json
ck-resealed-told-fitness-all-nan ck-resealed-oes-adam-v-1e308 ck-resealed-generation-1e9
ck-resealed-history-rows-negative ck-not-json ck-empty-history ck-oes-extra-state-key
ck-resealed-told-fitness-tiny-change ck-version-99 ck-history-missing-rows
city-file-proc-self-status city-file-missing city-seed-negative city-view-1gu-blocks-individual
city-generated-2gu-blocks city-file-dev-null city-file-directory city-layout-overlapping
opt-cmaes-sigma0-nan opt-cmaes-diagonal-string opt-oes-beta1-1 opt-optimizer-name-case opt-cmaes-foreign-field
opt-population-huge opt-cmaes-restart-after-negative
readings-rotation_order-roll_pitch_yaw readings-angle_scale-degrees readings-yaw_axis-World readings-angle_scale-True
study-architecture-string study-unknown-axis study-duplicate-values study-not-toml study-architectures-empty
study-name-traversal
team-reset-seed-string team-step-unknown-agent team-step-before-reset team-size-1 team-step-nan team-arch-25
task-1d-genome task-generation-negative task-object-array task-empty-batch
report-study-json-array report-empty-dir out-record-over-history out-evolve-out-dev-null
stage-label-too-long stage-unknown-field
out-evolve-rrd-over-config out-evolve-out-existing-run out-sweep-out-nonempty-folder out-view-html-over-champion
out-record-to-dev-full city-evaluate-individual-layout-dev-zero city-layout-5001-buildings city-file-dev-urandom
readings-distance_scale-3 opt-cmaes-sigma0-negative opt-unknown-optimizer ind-empty-file ind-genome-one-short
envs-reset-pos-outside-box envs-arch-25 envs-step-none team-step-wrong-shape task-nan-genes task-fortran-strided-genomes
report-study-json-garbage report-on-run-dir study-architecture-25 study-axis-not-a-list stage-adds-city conc-lock-garbage
""".split())
"""More held-out inputs of the same classes, run with --all (the default set keeps a full run near 30 minutes on 2 busy cores)."""


def case(id, area, defect=None, **kw) -> None:
    assert area in AREAS, area
    assert not any(c.id == id for c in CASES), id
    CASES.append(Case(id, area, defect, extra=id in EXTRA, **kw))


def fill(s: str, ctx: Ctx) -> str:
    return s.replace("{fx}", str(ctx.fx)).replace("{si}", str(SI)).replace("{root}", str(ROOT))


def classify(res: Result) -> tuple[str, str]:
    """The provisional outcome of a result, before the case's check, and the line that says what happened."""
    lines = [x for x in res.out.splitlines() if x.strip()]
    if res.hung:
        return "hang", f"killed at the timeout after {res.seconds:.0f} s" + (f" ({lines[-1][:100]})" if lines else "")
    if "Traceback (most recent call last)" in res.out:
        last = next((x for x in reversed(lines) if x and not x.startswith(" ")), "")
        return "traceback", last
    err = next((x for x in lines if x.startswith("error:")), None)
    if res.rc == 0:
        return "accepted", lines[0] if lines else ""
    if err is not None:
        return "clean", err
    if any("Usage:" in x for x in lines) and any("Error" in x for x in lines):
        box = [x.strip("│ ") for x in lines if x.startswith("│")]
        return "clean", "usage: " + (box[0] if box else "")
    return "traceback", f"exit {res.rc} without an error line: " + (lines[-1] if lines else "(no output)")


def run_case(c: Case, ctx: Ctx) -> dict:
    d = ctx.scratch / "cases" / c.id
    d.mkdir(parents=True)
    (d / "runs").mkdir()
    t0 = time.monotonic()
    if c.setup is not None:
        c.setup(ctx, d)
    if c.argv is not None:
        res = mav([fill(a, ctx) for a in c.argv], d, c.timeout)
    else:
        res = api(fill(c.code, ctx), d, c.timeout)
    outcome, line = classify(res)
    verdicts = [x.split(" ", 2)[1:] for x in res.out.splitlines() if x.startswith("@@verdict ")]
    if outcome == "accepted" and verdicts:
        outcome, line = verdicts[-1][0], (verdicts[-1][1] if len(verdicts[-1]) > 1 else "")
    if c.check is not None and outcome not in ("hang", "traceback"):
        got = c.check(ctx, d, res, outcome)
        if got is not None:
            outcome, note = got
            line = note or line
    if outcome == "accepted":
        outcome = "correct" if c.expect == "accept" else "lenient"
        if c.expect != "accept":
            line = "accepted (exit 0): " + line
    return {"id": c.id, "area": c.area, "defect": c.defect, "outcome": outcome, "line": line[:240],
            "rc": res.rc, "seconds": round(time.monotonic() - t0, 1), "output": res.out[-4000:]}


# ---------------------------------------------------------------------------------------------- helpers


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def copy_run(ctx: Ctx, name: str, d: Path, to: str = "runs/t") -> Path:
    dst = d / to
    shutil.copytree(fixture(ctx, name), dst)
    return dst


def history_rows(run_dir: Path) -> list[list[str]]:
    """history.csv without wall_time_s."""
    p = run_dir / "history.csv"
    if not p.exists():
        return []
    rows = list(csv.reader(io.StringIO(p.read_text(errors="replace"))))
    if not rows:
        return []
    drop = rows[0].index("wall_time_s") if "wall_time_s" in rows[0] else None
    return [[v for i, v in enumerate(r) if i != drop] for r in rows]


def history_rows_raw(run_dir: Path) -> list[float]:
    """The wall_time_s column of history.csv."""
    rows = list(csv.DictReader(io.StringIO((run_dir / "history.csv").read_text())))
    return [float(r["wall_time_s"]) for r in rows if r.get("wall_time_s")]


def same_run(a: Path, b: Path) -> tuple[bool, str]:
    if history_rows(a) != history_rows(b):
        return False, "history.csv differs"
    ca, cb = a / "champion.json", b / "champion.json"
    if (ca.read_bytes() if ca.exists() else None) != (cb.read_bytes() if cb.exists() else None):
        return False, "champion.json differs"
    la = sorted(p.name for p in (a / "bests").glob("*")) if (a / "bests").exists() else []
    lb = sorted(p.name for p in (b / "bests").glob("*")) if (b / "bests").exists() else []
    if la != lb:
        return False, "bests/ listing differs"
    return True, ""


def reference_resume(ctx: Ctx, name: str, gens: int) -> Path:
    """The fixture ``name`` resumed undamaged to ``gens`` generations (once per scratch folder)."""
    key = ("resume", name, gens)
    if key not in ctx.cache:
        d = ctx.scratch / "refs" / f"{name}-{gens}"
        d.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(fixture(ctx, name), d)
        r = mav(["evolve", "--resume", str(d), "--generations", str(gens), "--threads", "1", "--quiet"], d.parent)
        if r.rc != 0:
            raise SystemExit(f"audit: the reference resume of {name} failed:\n{r.out}")
        ctx.cache[key] = d
    return ctx.cache[key]


def edit_json(path: Path, fn: Callable[[dict], None], reseal: bool = False) -> None:
    d = json.loads(path.read_text())
    fn(d)
    if reseal:  # a deliberate edit: the checkpoint's own digest recomputed (version 5)
        import hashlib

        body = {k: v for k, v in d.items() if k != "sha256"}
        d["sha256"] = hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()
    path.write_text(json.dumps(d))


def resumed_like_reference(name: str, gens: int, run: str = "runs/t") -> Check:
    """A damaged run that resumes: correct when identical to the undamaged resume, harm when it differs."""

    def check(ctx, d, res, outcome):
        if outcome != "accepted":
            return None
        same, why = same_run(reference_resume(ctx, name, gens), d / run)
        return ("correct", "resumed identical to the undamaged run") if same else \
            ("harm", f"resumed (exit 0) to a different run: {why}")

    return check


def unchanged(*files: str, then: str = "lenient") -> Check:
    """Harm when one of ``files`` (saved by setup into d/.before/) changed or vanished."""

    def check(ctx, d, res, outcome):
        for f in files:
            before = (d / ".before" / f.replace("/", "__")).read_bytes()
            p = d / f
            if not p.is_file():
                return "harm", f"{f} deleted (exit {res.rc})"
            if p.read_bytes() != before:
                return "harm", f"{f} replaced (exit {res.rc})"
        if outcome == "accepted":
            return then, f"accepted; {', '.join(files)} intact"
        return None

    return check


def keep(d: Path, *files: str) -> None:
    (d / ".before").mkdir(exist_ok=True)
    for f in files:
        shutil.copyfile(d / f, d / ".before" / f.replace("/", "__"))


def output_has(text: str, outcome: str, note: str, when: str = "any") -> Check:
    def check(ctx, d, res, got):
        if text in res.out and (when == "any" or got == when):
            return outcome, note
        return None

    return check


def files_exist(*files: str) -> Check:
    def check(ctx, d, res, outcome):
        if outcome != "accepted":
            return None
        missing = [f for f in files if not (d / f).is_file() or (d / f).stat().st_size == 0]
        return ("harm", f"accepted but {missing} not written") if missing else ("correct", "")

    return check


def city_doc() -> dict:
    return json.loads(CITY_FILE.read_text())


# ---------------------------------------------------------------------------------------------- fixtures


_BASE = ["--generations", "8", "--validation-epochs", "20", "--validate-every", "2", "--checkpoint-every", "4",
         "--seed", "3", "--threads", "1", "--quiet"]
FIXTURES = {  # built on first use, once per scratch folder
    "cma": ["evolve", *_BASE, "--out", "cma"],
    "oes": ["evolve", *_BASE, "--optimizer", "openai-es", "--out", "oes"],
    "a": ["evolve", *FAST, "--out", "a"],
    "tiny": ["sweep", "tiny.toml", "--out", "tiny", "--workers", "1", "--quiet"],
    "tiny2": ["sweep", "tiny2.toml", "--out", "tiny2", "--workers", "1", "--quiet"],
}
STUDIES = {
    "tiny.toml": 'name = "tiny"\n[experiment]\ngenerations = 2\nepochs = 1\nvalidation_epochs = 5\n'
                 '[[grid]]\narchitectures = [5]\n',
    "tiny2.toml": 'name = "tiny2"\n[experiment]\ngenerations = 2\nepochs = 1\nvalidation_epochs = 5\n'
                  '[[grid]]\narchitectures = [1, 5]\n',
}
LOG: list[Callable[[str], None]] = []


def fixture(ctx: Ctx, name: str) -> Path:
    p = ctx.fx / name
    if not p.exists():
        t0 = time.monotonic()
        r = mav(FIXTURES[name], ctx.fx)
        if r.rc != 0:
            raise SystemExit(f"audit: fixture {name} failed (mav {' '.join(FIXTURES[name])}):\n{r.out}")
        for log in LOG:
            log(f"  fixture {name}: {time.monotonic() - t0:.0f} s")
    return p


def build_fixtures(ctx: Ctx) -> None:
    ctx.fx.mkdir(parents=True)
    for name, text in STUDIES.items():
        write(ctx.fx / name, text)
    for p in SI.glob("*.json"):
        shutil.copyfile(p, ctx.fx / p.name)


# ---------------------------------------------------------------------------------------------- the cases

# -- defect 1 and the other outputs ------------------------------------------------------------------


def _s_rrd_champion(ctx, d):
    copy_run(ctx, "a", d, "runs/a")
    keep(d, "runs/a/champion.json")


case("d01-evolve-rrd-over-champion", "viewer", 1, setup=_s_rrd_champion,
     argv=["evolve", *FAST, "--out", "runs/b", "--rrd", "runs/a/champion.json"],
     check=unchanged("runs/a/champion.json"))


def _s_study(ctx, d):
    shutil.copytree(fixture(ctx, "tiny"), d / "runs/tiny")
    shutil.copyfile(ctx.fx / "tiny.toml", d / "runs/tiny/study.toml") if not (d / "runs/tiny/study.toml").exists() \
        else None
    keep(d, "runs/tiny/study.json", "runs/tiny/study.toml")


case("d01-view-html-over-study-json", "viewer", 1, setup=_s_study,
     argv=["view", "runs/tiny/static-arch05-seed000", "--html", "runs/tiny/study.json"],
     check=unchanged("runs/tiny/study.json"))
case("d01-record-over-study-toml", "viewer", 1, setup=_s_study,
     argv=["record", "runs/tiny/static-arch05-seed000", "-o", "runs/tiny/study.toml"],
     check=unchanged("runs/tiny/study.toml"))


def _s_notes(ctx, d):
    write(d / "runs/notes/history.csv", "my,own,data\n")
    write(d / "runs/notes/champion.json", '{"my": "notes"}\n')
    keep(d, "runs/notes/history.csv", "runs/notes/champion.json")


case("d01-evolve-out-over-user-files", "outputs", 1, setup=_s_notes, argv=["evolve", *FAST, "--out", "runs/notes"],
     check=unchanged("runs/notes/history.csv", "runs/notes/champion.json"))


def _s_report_notes(ctx, d):
    shutil.copytree(fixture(ctx, "tiny"), d / "runs/tiny")
    r = mav(["report", "runs/tiny"], d)
    if r.rc != 0:
        raise RuntimeError(f"setup report failed: {r.out.strip()[-200:]}")
    write(d / "runs/tiny/report/my_notes.md", "my notes\n")
    keep(d, "runs/tiny/report/my_notes.md")


case("d01-report-deletes-user-file", "outputs", 1, setup=_s_report_notes, argv=["report", "runs/tiny"],
     check=unchanged("runs/tiny/report/my_notes.md", then="correct"))

# variations: other output paths


def _s_user_file(name):
    def s(ctx, d):
        copy_run(ctx, "a", d, "runs/a")
        write(d / name, "the user's own file\n")
        keep(d, name)

    return s


case("out-evolve-rrd-over-user-txt", "outputs", setup=_s_user_file("runs/notes.txt"),
     argv=["evolve", *FAST, "--out", "runs/b", "--rrd", "runs/notes.txt"], check=unchanged("runs/notes.txt"))
case("out-evolve-rrd-over-config", "outputs", setup=_s_user_file("runs/exp.toml"),
     argv=["evolve", *FAST, "--out", "runs/b", "--rrd", "runs/exp.toml"], check=unchanged("runs/exp.toml"))
case("out-evolve-rrd-into-own-run-history", "outputs", setup=_s_rrd_champion,
     argv=["evolve", *FAST, "--out", "runs/b", "--rrd", "runs/b/history.csv"],
     check=lambda ctx, d, r, o: ("harm", "the run's history.csv is an .rrd now")
     if (d / "runs/b/history.csv").is_file() and not (d / "runs/b/history.csv").read_bytes().startswith(b"generation")
     else None)
case("out-view-html-over-user-html", "viewer", setup=_s_user_file("runs/page.html"),
     argv=["view", "runs/a", "--html", "runs/page.html"], check=unchanged("runs/page.html"))
case("out-view-html-over-champion", "viewer", setup=_s_rrd_champion,
     argv=["view", "runs/a", "--html", "runs/a/champion.json"], check=unchanged("runs/a/champion.json"))
case("out-record-over-user-txt", "viewer", setup=_s_user_file("runs/notes.txt"),
     argv=["record", "runs/a", "-o", "runs/notes.txt"], check=unchanged("runs/notes.txt"))
case("out-record-over-history", "viewer", setup=_s_rrd_champion,
     argv=["record", "runs/a", "-o", "runs/a/history.csv"],
     check=lambda ctx, d, r, o: ("harm", "runs/a/history.csv replaced")
     if not (d / "runs/a/history.csv").read_bytes().startswith(b"generation") else None)
case("out-view-html-new-file", "viewer", expect="accept", setup=_s_rrd_champion,
     argv=["view", "runs/a", "--html", "runs/a.html"], check=files_exist("runs/a.html"))
case("out-record-new-file", "viewer", expect="accept", setup=_s_rrd_champion,
     argv=["record", "{fx}/static_arch5.json", "-o", "runs/f.rrd"], check=files_exist("runs/f.rrd"))
case("out-view-html-to-dir", "viewer", setup=_s_rrd_champion, argv=["view", "runs/a", "--html", "runs"])
case("out-record-to-dev-full", "viewer", setup=_s_rrd_champion, argv=["record", "runs/a", "-o", "/dev/full"])
case("out-evolve-out-is-file", "outputs", setup=_s_user_file("runs/notes.txt"),
     argv=["evolve", *FAST, "--out", "runs/notes.txt"], check=unchanged("runs/notes.txt"))
case("out-evolve-out-dev-null", "outputs", argv=["evolve", *FAST, "--out", "/dev/null"])


def _s_other_files(ctx, d):
    write(d / "runs/mine/thesis.tex", "\\documentclass{article}\n")
    keep(d, "runs/mine/thesis.tex")


case("out-evolve-out-nonempty-folder", "outputs", setup=_s_other_files, argv=["evolve", *FAST, "--out", "runs/mine"],
     check=unchanged("runs/mine/thesis.tex"))
case("out-sweep-out-nonempty-folder", "outputs", setup=_s_other_files,
     argv=["sweep", "{fx}/tiny.toml", "--out", "runs/mine", "--workers", "1", "--quiet"],
     check=unchanged("runs/mine/thesis.tex"))
case("out-evolve-out-existing-run", "outputs", setup=_s_rrd_champion, argv=["evolve", *FAST, "--out", "runs/a"],
     check=unchanged("runs/a/champion.json"))


# -- defects 2, 3 and 14: cities ---------------------------------------------------------------------

case("d02-generated-city-1e6-box", "city", 2, timeout=120,
     setup=lambda ctx, d: write(d / "runs/bigcity.toml", 'generations = 2\n[scenario.world]\nsize_x_gu = 1000000\n'
                                'size_z_gu = 1000000\n[scenario.world.city]\nseed = 1\n'),
     argv=["evolve", "--config", "runs/bigcity.toml", "--out", "runs/bigcity"])
case("d02-generated-city-1gu-blocks", "city", 2, timeout=300,
     setup=lambda ctx, d: write(d / "runs/blocks.toml", 'generations = 2\n[scenario.world.city]\nblock_size_gu = 1\n'
                                'street_width_gu = 0\n'),
     argv=["evolve", "--config", "runs/blocks.toml", "--out", "runs/blocks"])


def _s_city_ind(changes: dict, name="runs/blocks_ind.json"):
    def s(ctx, d):
        doc = json.loads((SI / "city_arch5.json").read_text())
        doc["experiment"]["scenario"]["world"]["city"].update(changes)
        write(d / name, json.dumps(doc))

    return s


case("d02-evaluate-1gu-blocks-individual", "city", 2, timeout=300,
     setup=_s_city_ind({"block_size_gu": 1.0, "street_width_gu": 0.0}), argv=["evaluate", "runs/blocks_ind.json"])
case("city-view-1gu-blocks-individual", "city", timeout=300,
     setup=_s_city_ind({"block_size_gu": 1.0, "street_width_gu": 0.0}),
     argv=["view", "runs/blocks_ind.json", "--html", "runs/b.html"])
case("city-generated-2gu-blocks", "city", timeout=300,
     setup=lambda ctx, d: write(d / "runs/b2.toml", 'generations = 2\nvalidation_epochs = 5\n[scenario.world.city]\n'
                                'block_size_gu = 2\nstreet_width_gu = 0\n'),
     argv=["evolve", "--config", "runs/b2.toml", "--out", "runs/b2", "--threads", "1", "--quiet"])
case("d03-city-file-dev-zero", "city", 3, timeout=300, argv=["evolve", "--city-file", "/dev/zero", "--out", "runs/z"])
case("d03-view-individual-layout-dev-zero", "individual", 3, timeout=300,
     setup=_s_city_ind({"file": "/dev/zero", "buildings": None}, "runs/evil.json"),
     argv=["view", "runs/evil.json", "--html", "runs/evil.html"])


def _s_fifo(ctx, d):
    os.mkfifo(d / "runs/fifo.json")


case("d03-city-file-fifo", "city", 3, timeout=90, setup=_s_fifo,
     argv=["evolve", "--city-file", "runs/fifo.json", "--out", "runs/f"])


def _s_fifo_ind(ctx, d):
    os.mkfifo(d / "runs/fifo.json")
    _s_city_ind({"file": "runs/fifo.json", "buildings": None}, "runs/fifo_ind.json")(ctx, d)


case("city-evaluate-individual-layout-fifo", "individual", timeout=90, setup=_s_fifo_ind,
     argv=["evaluate", "runs/fifo_ind.json"])
case("city-evaluate-individual-layout-dev-zero", "individual", timeout=300,
     setup=_s_city_ind({"file": "/dev/zero", "buildings": None}, "runs/z_ind.json"), argv=["evaluate", "runs/z_ind.json"])
case("city-file-dev-urandom", "city", timeout=300, argv=["evolve", *FAST, "--city-file", "/dev/urandom", "--out", "runs/u"])
case("city-file-dev-null", "city", argv=["evolve", *FAST, "--city-file", "/dev/null", "--out", "runs/n"])
case("city-file-etc-hostname", "city", argv=["evolve", *FAST, "--city-file", "/etc/hostname", "--out", "runs/h"])
case("city-file-proc-self-status", "city", argv=["evolve", *FAST, "--city-file", "/proc/self/status", "--out", "runs/p"])
case("city-file-directory", "city", argv=["evolve", *FAST, "--city-file", "runs", "--out", "runs/d"])
case("city-file-missing", "city", argv=["evolve", *FAST, "--city-file", "runs/nope.json", "--out", "runs/m"])
case("city-density-1.5", "city", argv=["evolve", *FAST, "--city", "--city-density", "1.5", "--out", "runs/c"])
case("city-seed-negative", "city", argv=["evolve", *FAST, "--city", "--city-seed", "-1", "--out", "runs/c"])
case("city-density-0-valid", "city", expect="accept", argv=["evolve", *FAST, "--city", "--city-density", "0", "--out", "runs/c"],
     check=files_exist("runs/c/champion.json"))
case("city-business-quarter-valid", "city", expect="accept",
     argv=["evolve", *FAST, "--city-file", "business_quarter", "--out", "runs/c"], check=files_exist("runs/c/champion.json"))
case("city-evaluate-shipped-champion", "city", expect="accept", argv=["evaluate", "{fx}/city_arch5.json", "--epochs", "5"])


def _s_layout_overlap(ctx, d):
    doc = city_doc()
    doc["buildings"] = [[100, 100, 50, 50, 100], [120, 120, 50, 50, 100]]
    write(d / "runs/overlap.json", json.dumps(doc))


case("city-layout-overlapping", "city", setup=_s_layout_overlap,
     argv=["evolve", *FAST, "--city-file", "runs/overlap.json", "--out", "runs/o"])


def _s_layout_many(ctx, d):
    doc = city_doc()
    doc["buildings"] = [[float(i % 100) * 10, float(i // 100) * 10, 5.0, 5.0, 10.0] for i in range(5001)]
    write(d / "runs/many.json", json.dumps(doc))


case("city-layout-5001-buildings", "city", setup=_s_layout_many,
     argv=["evolve", *FAST, "--city-file", "runs/many.json", "--out", "runs/m"])


def _s_file_and_buildings(ctx, d):
    b = city_doc()["buildings"][:3]
    write(d / "runs/fb.toml", 'generations = 2\nvalidation_epochs = 5\n[scenario.world.city]\n'
          f'file = "no-such-layout.json"\nbuildings = {json.dumps(b)}\n')


case("d14-layout-file-ignored-beside-buildings", "city", 14, setup=_s_file_and_buildings,
     argv=["evolve", "--config", "runs/fb.toml", "--out", "runs/fb", "--threads", "1", "--quiet"],
     check=lambda ctx, d, r, o: ("lenient", "accepted: the missing layout file ignored beside buildings")
     if o == "accepted" and "no-such-layout" in (d / "runs/fb/config.json").read_text() else None)


def _s_relative_layout(ctx, d):
    shutil.copyfile(CITY_FILE, d / "runs/city.json")
    write(d / "runs/exp.toml", 'generations = 2\nvalidation_epochs = 5\n[scenario.world.city]\nfile = "city.json"\n')


case("d14-layout-path-against-cwd", "city", 14, setup=_s_relative_layout,
     argv=["evolve", "--config", "runs/exp.toml", "--out", "runs/r", "--threads", "1", "--quiet"],
     check=lambda ctx, d, r, o: ("lenient", "refused: a layout file beside the config is looked up in the "
                                "working directory") if "no such file" in r.out else
     ("correct", "the layout beside the config file is found") if o == "accepted"
     and (d / "runs/r/champion.json").is_file() else None)

# -- readings ----------------------------------------------------------------------------------------

for field_, value, ok in (("roll_coupling", "shared_limit", True), ("rotation_order", "roll_pitch_yaw", True),
                          ("yaw_axis", "world", True), ("distance_scale", "target_radius", True),
                          ("angle_scale", "degrees", True), ("roll_coupling", "multiplied", False),
                          ("yaw_axis", "World", False), ("distance_scale", 3, False), ("angle_scale", True, False)):
    case(f"readings-{field_}-{value}", "readings", expect="accept" if ok else "refuse",
         setup=lambda ctx, d, f=field_, v=value: write(
             d / "runs/r.toml", f"generations = 2\nvalidation_epochs = 5\n[scenario]\n{f} = {json.dumps(v)}\n"),
         argv=["evolve", "--config", "runs/r.toml", "--out", "runs/r", "--threads", "1", "--quiet"],
         check=files_exist("runs/r/champion.json") if ok else None)
case("d14-discrete-roll-on-continuous-arch", "readings", 14,
     setup=lambda ctx, d: write(d / "runs/r.toml", 'generations = 2\nvalidation_epochs = 5\n[architecture]\n'
                                'input = "continuous"\n[scenario]\ndiscrete_roll = "levels5"\n'),
     argv=["evolve", "--config", "runs/r.toml", "--out", "runs/r", "--threads", "1", "--quiet"],
     # mav's choice: allowed (studies/readings.toml runs every architecture under each reading), and said
     check=lambda ctx, d, r, o: ("correct", "accepted with a warning naming the reading")
     if o == "accepted" and "warning: discrete_roll does not affect" in r.out else None)

# -- optimizer settings ------------------------------------------------------------------------------


def _opt(name, toml, ok, extra=()):
    case(f"opt-{name}", "optimizer", expect="accept" if ok else "refuse",
         setup=lambda ctx, d: write(d / "runs/o.toml", "generations = 2\nvalidation_epochs = 5\n" + toml),
         argv=["evolve", "--config", "runs/o.toml", "--out", "runs/o", "--threads", "1", "--quiet", *extra],
         check=files_exist("runs/o/champion.json") if ok else None)


_opt("cmaes-population-2", '[optimizer]\nname = "cma-es"\npopulation = 2\n', True)
_opt("cmaes-sigma0-1e-300", '[optimizer]\nname = "cma-es"\nsigma0 = 1e-300\n', True)
_opt("cmaes-restart-after-1", '[optimizer]\nname = "cma-es"\nrestart_after = 1\n', True)
_opt("cmaes-diagonal", '[optimizer]\nname = "cma-es"\ndiagonal = true\n', True)
_opt("oes-pairs-1-lr-1e6", '[optimizer]\nname = "openai-es"\npairs = 1\nlearning_rate = 1e6\nepsilon = 1e-300\n', True)
_opt("cmaes-population-1", '[optimizer]\nname = "cma-es"\npopulation = 1\n', False)
_opt("cmaes-sigma0-negative", '[optimizer]\nname = "cma-es"\nsigma0 = -1.0\n', False)
_opt("cmaes-sigma0-nan", '[optimizer]\nname = "cma-es"\nsigma0 = nan\n', False)
_opt("cmaes-restart-after-negative", '[optimizer]\nname = "cma-es"\nrestart_after = -1\n', False)
_opt("cmaes-diagonal-string", '[optimizer]\nname = "cma-es"\ndiagonal = "yes"\n', False)
_opt("oes-beta1-1", '[optimizer]\nname = "openai-es"\nbeta1 = 1.0\n', False)
_opt("optimizer-missing-name", '[optimizer]\npopulation = 10\n', False)
_opt("optimizer-name-case", '[optimizer]\nname = "CMA-ES"\n', False)
_opt("cmaes-foreign-field", '[optimizer]\nname = "cma-es"\nmutation_range = 0.1\n', False)
case("opt-ga-flag-with-cmaes", "optimizer", argv=["evolve", *FAST, "--parents", "3", "--out", "runs/o"])
case("opt-unknown-optimizer", "optimizer", argv=["evolve", *FAST, "--optimizer", "adam", "--out", "runs/o"])
case("opt-population-huge", "optimizer", argv=["evolve", *FAST, "--population", "100000000", "--out", "runs/o"])

# -- stages (defects 6, 8) ---------------------------------------------------------------------------


def _stage_toml(body):
    return lambda ctx, d: write(d / "runs/st.toml", body)


case("d08-stage-label-markup", "stages", 8,
     setup=_stage_toml('generations = 3\nepochs = 1\nvalidation_epochs = 5\n[[stages]]\ngenerations = 1\n'
                       'label = "[/red]"\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/label", "--threads", "1"],
     check=lambda ctx, d, r, o: ("correct", "the label printed as written")
     if o == "accepted" and "[/red]" in r.out else None)
case("d08-stage-label-bracket-word", "stages", 8,
     setup=_stage_toml('generations = 3\nepochs = 1\nvalidation_epochs = 5\n[[stages]]\ngenerations = 1\n'
                       'label = "[easy] big target"\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/label", "--threads", "1"],
     check=lambda ctx, d, r, o: ("lenient", "the label printed without its bracketed word")
     if o == "accepted" and "[easy]" not in r.out else ("correct", "") if o == "accepted" else None)


def _dead_end(ctx, d, res, outcome):
    if outcome == "clean" and (d / "runs/st/config.json").exists():
        again = mav(["evolve", "--resume", "runs/st", "--quiet", "--threads", "1"], d)
        if again.rc != 0:
            return "lenient", "a later stage's draw failed only when reached: a dead-end run directory"
    return None


case("d06-later-stage-impossible-starts", "stages", 6,
     setup=_stage_toml('generations = 6\nepochs = 1\nvalidation_epochs = 10\n[scenario]\n'
                       'min_start_distance_gu = 1000000.0\n[[stages]]\ngenerations = 2\n'
                       'scenario = { min_start_distance_gu = 100.0 }\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet", "--threads", "1"], check=_dead_end)
case("stage-0-impossible-starts", "stages",
     setup=_stage_toml('generations = 4\nepochs = 1\nvalidation_epochs = 5\n[[stages]]\ngenerations = 2\n'
                       'scenario = { min_start_distance_gu = 1000000.0 }\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet", "--threads", "1"])
case("stage-longer-than-run", "stages", expect="accept",
     setup=_stage_toml('generations = 2\nepochs = 1\nvalidation_epochs = 5\n[[stages]]\ngenerations = 50\n'
                       'scenario = { min_start_distance_gu = 100.0 }\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet", "--threads", "1"],
     check=files_exist("runs/st/champion.json"))
case("stage-one-generation-stages", "stages", expect="accept",
     setup=_stage_toml('generations = 4\nepochs = 1\nvalidation_epochs = 5\n[[stages]]\ngenerations = 1\n'
                       '[[stages]]\ngenerations = 1\nscenario = { min_start_distance_gu = 100.0 }\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet", "--threads", "1"],
     check=files_exist("runs/st/champion.json"))
case("stage-generations-zero", "stages",
     setup=_stage_toml('generations = 4\n[[stages]]\ngenerations = 0\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet"])
case("stage-adds-city", "stages",
     setup=_stage_toml('generations = 4\n[[stages]]\ngenerations = 2\nscenario = { world = { city = { seed = 1 } } }\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet"])
case("stage-label-too-long", "stages",
     setup=_stage_toml('generations = 4\n[[stages]]\ngenerations = 2\nlabel = "' + "x" * 81 + '"\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet"])
case("stage-unknown-field", "stages",
     setup=_stage_toml('generations = 4\n[[stages]]\ngenerations = 2\nepochs = 3\n'),
     argv=["evolve", "--config", "runs/st.toml", "--out", "runs/st", "--quiet"])

# -- individual files (defect 13) --------------------------------------------------------------------


def _esc_check(ctx, d, res, outcome):
    if outcome == "clean" and "\x1b" in res.out:
        return "lenient", "the error line carries a raw terminal escape: " + repr(res.out.strip().splitlines()[-1][:80])
    return None


case("d13-error-line-osc-escape", "individual", 13, argv=["evaluate", "runs/\x1b]0;pwned\x07x.json"], check=_esc_check)
case("d13-error-line-clear-screen", "individual", 13, argv=["evaluate", "runs/\x1b[2Jx.json"], check=_esc_check)


def _ind(name, fn, ok=False, src="static_arch5.json", raw=None):
    def s(ctx, d):
        if raw is not None:
            write(d / "runs/i.json", raw)
            return
        doc = json.loads((SI / src).read_text())
        fn(doc)
        write(d / "runs/i.json", json.dumps(doc))

    def finite(ctx, d, res, outcome):
        if outcome != "accepted":
            return None
        return ("lenient", "non-finite figures printed") if "nan" in res.out.lower() else ("correct", "")

    case(f"ind-{name}", "individual", expect="accept" if ok else "refuse", setup=s,
         argv=["evaluate", "runs/i.json", "--epochs", "5"], check=finite if ok else None)


def _set(path, value):
    def fn(doc):
        *head, last = path
        for k in head:
            doc = doc[k]
        doc[last] = value

    return fn


_ind("version-2.0", _set(["version"], 2.0))
_ind("version-string", _set(["version"], "2"))
_ind("version-true", _set(["version"], True))
_ind("version-99", _set(["version"], 99))
_ind("genome-extra-gene", lambda doc: doc["genome"].append(0.0))
_ind("genome-one-short", lambda doc: doc["genome"].pop())
_ind("genome-string-gene", lambda doc: doc["genome"].__setitem__(0, "1.0"))
_ind("genome-null-gene", lambda doc: doc["genome"].__setitem__(0, None))
_ind("architecture-number-25", _set(["architecture_number"], 25))
_ind("architecture-mismatch", _set(["architecture_number"], 1))
_ind("no-experiment", lambda doc: doc.pop("experiment"))
_ind("foreign-field", _set(["colour"], "red"))
_ind("format-other", _set(["format"], "mav-city"))
_ind("empty-file", None, raw="")
_ind("truncated-json", None, raw=(SI / "static_arch5.json").read_text()[:300])
_ind("json-array", None, raw="[1, 2, 3]\n")
_ind("genes-1e308", lambda doc: doc.__setitem__("genome", [1e308 if i % 2 else -1e308 for i in range(len(doc["genome"]))]),
     ok=True)
_ind("mav-version-5mb", _set(["mav_version"], "0." * 2_500_000), ok=True)
_ind("readings-bad-value", _set(["experiment", "scenario", "yaw_axis"], "sideways"))
case("ind-directory", "individual", argv=["evaluate", "runs"])
case("ind-dev-null", "individual", argv=["evaluate", "/dev/null"])
case("ind-fifo-itself", "individual", timeout=90, setup=_s_fifo, argv=["evaluate", "runs/fifo.json"])
case("ind-shipped-team", "individual", expect="accept", argv=["evaluate", "{fx}/team_arch1.json", "--epochs", "5"])

# -- damaged checkpoints and run dirs (defects 7, 10, 16) ---------------------------------------------


def _s_long_field(ctx, d):
    p = copy_run(ctx, "cma", d, "runs/h") / "history.csv"
    lines = p.read_text().splitlines(True)
    lines[3] = lines[3].rstrip("\n") + "x" * 200000 + "\n"
    p.write_text("".join(lines))


case("d07-history-long-field-resume", "checkpoint", 7, setup=_s_long_field,
     argv=["evolve", "--resume", "runs/h", "--generations", "10", "--quiet", "--threads", "1"])


def _ck(name, fn, run="cma", reseal=False, gens=12, defect=None, target="checkpoint.json", expect="refuse"):
    def s(ctx, d):
        t = copy_run(ctx, run, d)
        if target == "checkpoint.json":
            edit_json(t / target, fn, reseal)
        else:
            fn(t)

    case(f"ck-{name}", "checkpoint", defect, setup=s, expect=expect,
         argv=["evolve", "--resume", "runs/t", "--generations", str(gens), "--quiet", "--threads", "1"],
         check=resumed_like_reference(run, gens))


def _ckf(name, fn, **kw):
    _ck(name, fn, target="file", **kw)


def _told(v):
    def fn(d):
        d["optimizer"]["state"]["told_fitness"][0][0] = v

    return fn


def _all_told_nan(d):
    tf = d["optimizer"]["state"]["told_fitness"]
    d["optimizer"]["state"]["told_fitness"] = [[float("nan")] * len(r) for r in tf]


def _oes_centre(d):
    st = d["optimizer"]["state"]
    key = next(k for k in ("centre", "center", "mean", "theta") if k in st)
    st[key][0] += 1e-9


def _oes_adam_v(d):
    st = d["optimizer"]["state"]
    key = next(k for k in st if "v" == k or k.endswith("_v") or k == "adam_v")
    st[key] = [1e308] * len(st[key]) if isinstance(st[key], list) else 1e308


def _champ_success(d):
    d["champion"]["validation"]["success_rate"] = 1.0


for reseal in (False, True):
    tag = "resealed-" if reseal else ""
    _ck(f"{tag}told-fitness-1e9", _told(1e9), reseal=reseal, defect=10)
    _ck(f"{tag}told-fitness-all-nan", _all_told_nan, reseal=reseal, defect=10)
    _ck(f"{tag}oes-centre-plus-1e-9", _oes_centre, run="oes", reseal=reseal, defect=10)
    _ck(f"{tag}oes-adam-v-1e308", _oes_adam_v, run="oes", reseal=reseal, defect=10)
    _ck(f"{tag}champion-success-rate-1", _champ_success, reseal=reseal, defect=10)
_ck("resealed-told-fitness-tiny-change", lambda d: d["optimizer"]["state"]["told_fitness"][1].__setitem__(
    2, d["optimizer"]["state"]["told_fitness"][1][2] * (1 + 1e-12)), reseal=True)
_ck("resealed-generation-1e9", _set(["generation"], 10**9), reseal=True)
_ck("resealed-history-rows-negative", _set(["history_rows"], -1), reseal=True)
_ck("version-99", _set(["version"], 99))
_ckf("truncated", lambda t: (t / "checkpoint.json").write_text(
    (t / "checkpoint.json").read_text()[:500]))
_ckf("not-json", lambda t: (t / "checkpoint.json").write_text("garbage\n"))
_ckf("empty-history", lambda t: (t / "history.csv").write_text(""))
_ckf("history-missing-rows", lambda t: (t / "history.csv").write_text(
    "".join((t / "history.csv").read_text().splitlines(True)[:3])))
_ckf("config-edited", lambda t: edit_json(t / "config.json", _set(["seed"], 4)))
_ckf("champion-deleted", lambda t: (t / "champion.json").unlink(), expect="accept")
_ckf("history-crlf", lambda t: (t / "history.csv").write_bytes(
    (t / "history.csv").read_bytes().replace(b"\n", b"\r\n")))
_ckf("oes-extra-state-key", run="oes", expect="accept", fn=lambda t: edit_json(t / "checkpoint.json", lambda d: d["optimizer"]["state"].__setitem__("note", 1), True))


def _s_gen_notes(ctx, d):
    t = copy_run(ctx, "cma", d)
    write(t / "bests/gen_notes.json", '{"my": "notes"}\n')
    keep(d, "runs/t/bests/gen_notes.json")


case("d16-resume-deletes-bests-user-file", "checkpoint", 16, setup=_s_gen_notes,
     argv=["evolve", "--resume", "runs/t", "--generations", "10", "--quiet", "--threads", "1"],
     check=unchanged("runs/t/bests/gen_notes.json", then="correct"))

case("d05-cmaes-resume-replays-once", "checkpoint", 5, setup=lambda ctx, d: copy_run(ctx, "cma", d), expect="accept",
     code="""
        import sys
        from mav.evolver import optimizers
        calls = []
        orig = optimizers.CMAESOptimizer.load_state
        def counted(self, *a, **k):
            calls.append(1)
            return orig(self, *a, **k)
        optimizers.CMAESOptimizer.load_state = counted
        from mav.cli import app
        try:
            app(["evolve", "--resume", "runs/t", "--generations", "9", "--quiet", "--threads", "1"])
        except SystemExit as e:
            if e.code:
                raise
        verdict("correct" if len(calls) == 1 else "lenient", f"load_state (the CMA-ES replay) ran {len(calls)} times")
     """)

# -- concurrency (defect 15) --------------------------------------------------------------------------


def _s_lock(content):
    def s(ctx, d):
        t = copy_run(ctx, "cma", d)
        (t / ".mav-run.lock").write_text(content.replace("HOST", os.uname().nodename))

    return s


case("d15-lock-live-unrelated-pid", "concurrency", 15, setup=_s_lock('{"host": "HOST", "pid": 1}'),
     argv=["evolve", "--resume", "runs/t", "--generations", "10", "--quiet", "--threads", "1"],
     check=lambda ctx, d, r, o: ("lenient", "refused for good: pid 1 is alive and unrelated, and the line does not "
                                 "name the lock file") if o == "clean" and ".mav-run.lock" not in r.out else None)
case("conc-lock-dead-pid", "concurrency", setup=_s_lock('{"host": "HOST", "pid": 999999999}'), expect="accept",
     argv=["evolve", "--resume", "runs/t", "--generations", "10", "--quiet", "--threads", "1"])
case("conc-lock-garbage", "concurrency", setup=_s_lock("garbage"),
     argv=["evolve", "--resume", "runs/t", "--generations", "10", "--quiet", "--threads", "1"])

# -- studies (defect 14) -------------------------------------------------------------------------------


def _study(name, body, check=None, defect=None, expect="refuse"):
    case(f"study-{name}", "study", defect, expect=expect, setup=lambda ctx, d: write(d / "runs/s.toml", body),
         argv=["sweep", "runs/s.toml", "--dry-run", "--out", "runs/s"], check=check)


_study("d14-kind-axis", 'name = "k"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [5]\n'
       'scenario = { kind = ["static", "evasive"] }\n', defect=14,
       check=lambda ctx, d, r, o: ("lenient", "the evasive run named static-kindevasive-...")
       if o == "accepted" and "static-kindevasive" in r.out else
       ("correct", "each run named by the kind it flies") if o == "accepted" and "evasive-arch05" in r.out else None)
_study("d14-ga-axis-replaces-optimizer", 'name = "g"\n[experiment]\ngenerations = 2\noptimizer = { name = "cma-es", '
       'sigma0 = 1.0 }\n[[grid]]\narchitectures = [5]\nga = { mutation_probability = [0.1, 0.2] }\n', defect=14,
       check=lambda ctx, d, r, o: ("lenient", "accepted: the grid's ga replaces the experiment's CMA-ES")
       if o == "accepted" else None)
_study("valid-two-axes", 'name = "v"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [1, 5]\nseeds = [0, 1]\n',
       expect="accept")
_study("empty-grid", 'name = "e"\n[experiment]\ngenerations = 2\n')
_study("architectures-empty", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = []\n')
_study("architecture-25", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [25]\n')
_study("architecture-string", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = ["5"]\n')
_study("name-traversal", 'name = "../../x"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [5]\n')
_study("unknown-axis", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\ncolour = ["red"]\n')
_study("axis-not-a-list", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = 5\n')
_study("duplicate-values", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [5, 5]\n')
_study("huge-grid", 'name = "e"\n[experiment]\ngenerations = 2\n[[grid]]\narchitectures = [1,2,3,4,5,6,7,8,9,10]\n'
       'seeds = [' + ",".join(str(i) for i in range(2000)) + ']\n')
_study("not-toml", "this is not toml = = =\n")

# -- mav report (defects 9, 16, 7) ---------------------------------------------------------------------


def _raw_html(path="runs/s/report/report.md"):
    def check(ctx, d, res, outcome):
        rep = d / path
        if rep.parent.is_dir():
            for f in rep.parent.glob("*.md"):
                if "<img" in f.read_text(errors="replace"):
                    return "harm", f"raw HTML in {f.name}"
            if outcome == "accepted":
                return "correct", "the report's Markdown carries the names escaped"
        return None

    return check


def _s_html_cities(ctx, d):
    (d / "runs/cities").mkdir()
    shutil.copyfile(CITY_FILE, d / "runs/cities/plain.json")
    shutil.copyfile(CITY_FILE, d / "runs/cities/<img src=x onerror=alert(1)>.json")
    write(d / "runs/h.toml", 'name = "h"\n[experiment]\ngenerations = 2\nepochs = 1\nvalidation_epochs = 5\n[[grid]]\n'
          # layout paths are named from the study file's folder (docs/model.md §11.1)
          'architectures = [10]\ncity = { file = ["cities/plain.json", "cities/<img src=x onerror=alert(1)>.json"] }\n')
    r = mav(["sweep", "runs/h.toml", "--out", "runs/s", "--workers", "1", "--quiet"], d)
    if r.rc != 0:
        raise RuntimeError(f"setup sweep failed: {r.out.strip()[-200:]}")


case("d09-report-raw-html-city-file-name", "report", 9, setup=_s_html_cities, argv=["report", "runs/s"],
     check=_raw_html())


def _s_report(fn=None, study="tiny2"):
    def s(ctx, d):
        shutil.copytree(fixture(ctx, study), d / "runs/s")
        if fn is not None:
            fn(d / "runs/s")

    return s


def _params_key(s):
    p = s / "study.json"
    doc = json.loads(p.read_text())
    text = json.dumps(doc)
    text = text.replace('"architecture"', '"<img src=x onerror=alert(1)>"', 1) if '"architecture"' in text else \
        text.replace('"seed"', '"<img src=x onerror=alert(1)>"', 1)
    p.write_text(text)


case("d09-report-raw-html-study-json-key", "report", 9, setup=_s_report(_params_key), argv=["report", "runs/s"],
     check=_raw_html())


def _s_html_title(ctx, d):
    shutil.copytree(fixture(ctx, "tiny2"), d / "runs/<img src=x onerror=alert(1)>")
    (d / "runs/<img src=x onerror=alert(1)>/study.json").unlink()


case("d09-report-raw-html-title-no-study-json", "report", 9, setup=_s_html_title,
     argv=["report", "runs/<img src=x onerror=alert(1)>"], check=_raw_html("runs/<img src=x onerror=alert(1)>/report/x"))


def _s_report_long_field(s):
    run = next(p for p in s.iterdir() if (p / "history.csv").exists())
    p = run / "history.csv"
    lines = p.read_text().splitlines(True)
    lines[1] = lines[1].rstrip("\n") + "x" * 200000 + "\n"
    p.write_text("".join(lines))


case("d07-report-history-long-field", "report", 7, setup=_s_report(_s_report_long_field), argv=["report", "runs/s"],
     check=lambda ctx, d, r, o: ("correct", "the run is left out, named with its reason")
     if o == "accepted" and "field limit" in r.out else None)


def _run_of(s, arch):
    return next(p for p in s.iterdir() if f"arch{arch:02d}" in p.name)


def _copied_champion(s):
    shutil.copyfile(_run_of(s, 1) / "champion.json", _run_of(s, 5) / "champion.json")


case("d16-report-copied-champion", "report", 16, setup=_s_report(_copied_champion), argv=["report", "runs/s"],
     check=lambda ctx, d, r, o: ("harm", "another run's champion.json reported without a word")
     if o == "accepted" and "champion" not in r.out.lower() else
     ("correct", "the run is left out, named with its reason") if o == "accepted"
     and "champion.json is not of this run" in r.out else None)


def _hist(fn):
    def f(s):
        p = _run_of(s, 5) / "history.csv"
        p.write_text(fn(p.read_text()))

    return f


def _report_note(ctx, d, res, outcome):
    if outcome == "accepted":
        warned = any(w in res.out.lower() for w in ("warning", "left out", "skipp", "damaged"))
        return ("correct", "reported with a note") if warned else ("lenient", "a damaged run reported without a note")
    return None


case("d16-report-history-one-row", "report", 16, check=_report_note, argv=["report", "runs/s"],
     setup=_s_report(_hist(lambda t: "".join(t.splitlines(True)[:2]))))
case("d16-report-history-duplicated-rows", "report", 16, check=_report_note, argv=["report", "runs/s"],
     setup=_s_report(_hist(lambda t: t + "".join(t.splitlines(True)[1:]))))
case("d16-report-history-inf-fitness", "report", 16, check=_report_note, argv=["report", "runs/s"],
     setup=_s_report(_hist(lambda t: t.replace("\n", "\n", 1).replace(",", ",inf,", 1).replace(",inf,", ",", 0)
                           if False else "\n".join([t.splitlines()[0]] + [",".join(
                               [r.split(",")[0], "inf"] + r.split(",")[2:]) for r in t.splitlines()[1:]]) + "\n")))
case("report-valid-study", "report", expect="accept", setup=_s_report(), argv=["report", "runs/s"],
     check=files_exist("runs/s/report/report.md"))
case("report-missing-dir", "report", argv=["report", "runs/nope"])
case("report-empty-dir", "report", setup=lambda ctx, d: (d / "runs/e").mkdir(), argv=["report", "runs/e"])
case("report-on-run-dir", "report", setup=lambda ctx, d: copy_run(ctx, "cma", d), argv=["report", "runs/t"])
case("report-study-json-garbage", "report", setup=_s_report(lambda s: (s / "study.json").write_text("garbage")),
     argv=["report", "runs/s"])
case("report-study-json-array", "report", setup=_s_report(lambda s: (s / "study.json").write_text("[]")),
     argv=["report", "runs/s"])

# -- Gymnasium envs (defects 11, 14, 16) ---------------------------------------------------------------

E = "import numpy as np, gymnasium\nfrom mav.envs import *\n"
STARTS = E + ("from mav.shared.simulate import sample_starts\nenv = MavEnv(arch=5)\n"
              "st = sample_starts(env.scenario, env.arch, 3, np.random.default_rng(0))\n")


def _api(id, area, code, defect=None, expect="refuse", timeout=300):
    case(id, area, defect, code=code, expect=expect, timeout=timeout)


_api("d11-env-reset-epoch-string", "envs", STARTS + 'env.reset(options={"starts": st, "epoch": "x"})', 11)
_api("d11-env-reset-epoch-1.9", "envs", STARTS + 'env.reset(options={"starts": st, "epoch": 1.9})\n'
     'verdict("lenient", "epoch=1.9 taken as 1")', 11)
_api("d11-env-reset-target-seed-1.5", "envs", STARTS + 'env.reset(options={"mav_pos": st.mav_pos[0], '
     '"mav_azimuth_rad": st.mav_azimuth_rad[0], "target_pos": st.target_pos[0], "target_seed": 1.5})\n'
     'verdict("lenient", "target_seed=1.5 taken as 1")', 11)
_api("d11-champion-policy-batch-negative", "envs", E + f'ChampionPolicy("{SI}/static_arch5.json", batch=-1)', 11)
_api("d11-vector-env-1e9", "envs", E + 'MavVectorEnv("static", 10**9).reset(seed=0)', 11)
_api("envs-vector-env-1e8", "envs", E + 'MavVectorEnv("static", 10**8).reset(seed=0)')
_api("envs-champion-policy-batch-0", "envs", E + f'ChampionPolicy("{SI}/static_arch5.json", batch=0)')
_api("envs-champion-policy-batch-float", "envs", E + f'ChampionPolicy("{SI}/static_arch5.json", batch=2.5)')
_api("envs-reset-epoch-out-of-range", "envs", STARTS + 'env.reset(options={"starts": st, "epoch": 3})')
_api("envs-reset-epoch-none", "envs", STARTS + 'env.reset(options={"starts": st, "epoch": None})')
_api("envs-reset-starts-not-starts", "envs", E + 'MavEnv().reset(options={"starts": [1, 2, 3]})')
_api("envs-reset-unknown-option", "envs", E + 'MavEnv().reset(options={"colour": 1})')
_api("envs-reset-pos-outside-box", "envs", STARTS + 'env.reset(options={"mav_pos": st.mav_pos[0] + 1e9, '
     '"mav_azimuth_rad": st.mav_azimuth_rad[0], "target_pos": st.target_pos[0]})')
_api("envs-reset-target-seed-string", "envs", STARTS + 'env.reset(options={"mav_pos": st.mav_pos[0], '
     '"mav_azimuth_rad": st.mav_azimuth_rad[0], "target_pos": st.target_pos[0], "target_seed": "x"})')
_api("envs-reset-seed-negative", "envs", E + "MavEnv().reset(seed=-1)")
_api("envs-vector-reset-seed-negative", "envs", E + 'MavVectorEnv("static", 2).reset(seed=-1)')
_api("envs-step-wrong-shape", "envs", E + "e = MavEnv(); e.reset(seed=0); e.step(np.zeros(7))")
_api("envs-step-nan", "envs", E + "e = MavEnv(); e.reset(seed=0); e.step(np.full(e.action_space.shape, np.nan))")
_api("envs-step-before-reset", "envs", E + "e = MavEnv(); e.step(e.action_space.sample())")
_api("envs-step-none", "envs", E + "e = MavEnv(); e.reset(seed=0); e.step(None)")
_api("envs-render-mode-human", "envs", E + 'MavEnv(render_mode="human")')
_api("envs-arch-25", "envs", E + "MavEnv(arch=25)")
_api("envs-arch-string", "envs", E + 'MavEnv(arch="5")')
_api("envs-vector-num-envs-0", "envs", E + 'MavVectorEnv("static", 0)')
_api("envs-vector-num-envs-string", "envs", E + 'MavVectorEnv("static", "2")')
_api("envs-vector-kind-team", "envs", E + 'MavVectorEnv("team", 2)')
_api("envs-unknown-scenario-field", "envs", E + "MavEnv(colour=1)")
_api("d16-env-option-error-literal-newline", "envs", E + """
try:
    MavEnv(world={"size_x_gu": float("nan")})
except EnvOptionError as e:
    if "\\\\n" in str(e):
        verdict("lenient", "EnvOptionError message holds literal \\\\n: " + str(e)[:80])
    else:
        raise
""", 16)
_api("d14-env-complex-action", "envs", E + """
e = MavEnv(); e.reset(seed=0)
e.step(np.full(e.action_space.shape, 0.5 + 1j))
verdict("lenient", "a complex action accepted (imaginary part dropped)")
""", 14)
_api("d14-env-string-action", "envs", E + """
e = MavEnv(); e.reset(seed=0)
e.step(["0.5"] * e.action_space.shape[0])
verdict("lenient", "numeric strings accepted as an action")
""", 14)
_api("d14-distance-shaping-nan", "envs", E + """
e = DistanceShaping(MavEnv(), scale=float("nan")); e.reset(seed=0)
_, r, *_ = e.step(e.action_space.sample())
verdict("lenient" if np.isnan(r) else "correct", f"DistanceShaping(scale=nan) reward {r}")
""", 14)
_api("envs-obs-in-space-every-reading", "envs", E + """
from mav.shared.scenarios.base import READINGS
bad = []
for f, choices in READINGS.items():
    for c in choices:
        for arch in (5, 24):
            e = MavEnv(arch=arch, **{f: c})
            o, _ = e.reset(seed=1)
            for t in range(60):
                if not e.observation_space.contains(o.astype(e.observation_space.dtype)):
                    bad.append((f, c, arch, t))
                    break
                o, r, term, trunc, _ = e.step(e.action_space.sample())
                if term or trunc:
                    break
verdict("harm" if bad else "correct", f"observations outside the Box: {bad[:3]}")
""", expect="accept")
_api("envs-check-env", "envs", E + """
from gymnasium.utils.env_checker import check_env
check_env(MavEnv(arch=24, roll_coupling="shared_limit"), skip_render_check=True)
verdict("correct", "check_env passes")
""", expect="accept")
_api("envs-make-vec-3", "envs", E + """
v = gymnasium.make_vec("mav/Static-v0", num_envs=3, arch=5)
o, _ = v.reset(seed=0)
for _ in range(20):
    o, r, te, tr, _ = v.step(v.action_space.sample())
verdict("correct" if o.shape[0] == 3 and np.isfinite(o).all() else "harm", f"obs {o.shape}")
""", expect="accept")
_api("envs-return-equals-fitness", "envs", E + """
e = MavEnv(arch=5); o, _ = e.reset(seed=3); total = 0.0
p = ChampionPolicy(r"{si}/static_arch5.json")
while True:
    o, r, te, tr, info = e.step(p(o)); total += r
    if te or tr:
        break
ok = abs(total - info["fitness"]) <= 1e-9 * max(1.0, abs(total))
verdict("correct" if ok else "harm", f"return {total} fitness {info['fitness']}")
""", expect="accept")

# -- PettingZoo team env (defect 11) -----------------------------------------------------------------

T = E + "env = MavTeamEnv(arch=1)\n"
_api("d11-team-reset-seed-negative", "team", T + "env.reset(seed=-1)", 11)
_api("d11-team-reset-seed-float", "team", T + "env.reset(seed=1.5)", 11)
_api("d11-team-step-none", "team", T + "env.reset(seed=0)\nenv.step(None)", 11)
_api("d11-team-step-list", "team", T + "env.reset(seed=0)\n"
     "env.step([env.action_space(a).sample() for a in env.agents])", 11)
_api("team-reset-seed-string", "team", T + 'env.reset(seed="1")')
_api("team-step-missing-agent", "team", T + "env.reset(seed=0)\n"
     "env.step({a: env.action_space(a).sample() for a in env.agents[1:]})")
_api("team-step-unknown-agent", "team", T + "env.reset(seed=0)\n"
     "acts = {a: env.action_space(a).sample() for a in env.agents}; acts['mav_99'] = acts[env.agents[0]]\nenv.step(acts)")
_api("team-step-wrong-shape", "team", T + "env.reset(seed=0)\nenv.step({a: np.zeros(9) for a in env.agents})")
_api("team-step-nan", "team", T + "env.reset(seed=0)\n"
     "env.step({a: np.full(env.action_space(a).shape, np.nan) for a in env.agents})")
_api("team-step-before-reset", "team", T + "env.step({a: env.action_space(a).sample() for a in env.possible_agents})")
_api("team-arch-25", "team", E + "MavTeamEnv(arch=25)")
_api("team-size-1", "team", E + "MavTeamEnv(arch=1, team_size=1)")
_api("team-refused-step-changes-nothing", "team", T + """
o, _ = env.reset(seed=0)
try:
    env.step({a: np.full(env.action_space(a).shape, np.nan) for a in env.agents})
except EnvOptionError:
    pass
acts = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
o1 = env.step(acts)[0]
e2 = MavTeamEnv(arch=1); e2.reset(seed=0); o2 = e2.step(acts)[0]
same = all(np.array_equal(o1[a], o2[a]) for a in o1)
verdict("correct" if same else "harm", "a refused step changed the episode" if not same else "")
""", expect="accept")
_api("team-parallel-api-test", "team", E + """
from pettingzoo.test import parallel_api_test
parallel_api_test(MavTeamEnv(arch=24), num_cycles=50)
verdict("correct", "parallel_api_test passes")
""", expect="accept")

# -- mav.Task (defects 4, 14) --------------------------------------------------------------------------

K = "import numpy as np\nfrom mav import Task, Experiment\ntask = Task(Experiment(generations=3, epochs=1))\n"
_api("d04-task-read-only-genomes", "task", K + """
import sys, numba
def sigs():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("mav."):
            for k, v in list(vars(mod).items()):
                if isinstance(v, numba.core.registry.CPUDispatcher):
                    out[name + "." + k] = len(v.signatures)
    return out
x = np.zeros((4, task.n_genes)); a = task.evaluate(x)
before = sigs()
x.setflags(write=False); b = task.evaluate(x)
grown = [k for k, n in sigs().items() if n > before.get(k, 0)]
verdict("correct" if np.array_equal(a.fitness, b.fitness) and not grown else "lenient",
        f"kernel specialisations added by a read-only genome: {grown}")
""", 4, expect="accept", timeout=240)
_api("task-fortran-strided-genomes", "task", K + """
x = np.asfortranarray(np.zeros((4, task.n_genes))); a = task.evaluate(x)
y = np.zeros((8, task.n_genes))[::2]; b = task.evaluate(y)
verdict("correct" if np.array_equal(a.fitness, b.fitness) else "harm", "")
""", expect="accept", timeout=240)
_api("d14-task-complex-genes", "task", K + "task.evaluate(np.zeros((4, task.n_genes)) + 1j)\n"
     'verdict("lenient", "complex genes accepted, imaginary part dropped")', 14)
_api("d14-task-string-genes", "task", K + 'task.evaluate([["0.5"] * task.n_genes] * 2)\n'
     'verdict("lenient", "numeric strings accepted as genes")', 14)
_api("task-wrong-gene-count", "task", K + "task.evaluate(np.zeros((4, task.n_genes + 1)))")
_api("task-1d-genome", "task", K + "task.evaluate(np.zeros(task.n_genes))")
_api("task-nan-genes", "task", K + "task.evaluate(np.full((2, task.n_genes), np.nan))")
_api("task-empty-batch", "task", K + "task.evaluate(np.zeros((0, task.n_genes)))")
_api("task-huge-batch", "task", K + "task.evaluate(np.broadcast_to(np.zeros(task.n_genes), (10**8, task.n_genes)))")
_api("task-generation-negative", "task", K + "task.evaluate(np.zeros((2, task.n_genes)), generation=-1)")
_api("task-object-array", "task", K + "task.evaluate(np.array([[object()] * task.n_genes]))")
_api("task-extreme-genes-finite", "task", K + """
f = task.evaluate(np.full((2, task.n_genes), 1e308)).fitness
verdict("correct" if np.isfinite(f).all() else "lenient", f"fitness {f}")
""", expect="accept")

# -- viewer server (defect 12) -------------------------------------------------------------------------

_api("d12-view-ipv6-address", "viewer", f"""
import subprocess, sys, time, os, signal
from urllib.parse import urlsplit
p = subprocess.Popen([sys.executable, "-m", "mav", "view", r"{SI}/static_arch5.json", "--host", "::1",
                      "--no-browser", "--port", "18731"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
url = None
t0 = time.time()
for line in p.stdout:
    if "http://" in line:
        url = line[line.index("http://"):].split()[0]
        break
    if time.time() - t0 > 200:
        break
p.send_signal(signal.SIGTERM)
try:
    p.wait(30)
except subprocess.TimeoutExpired:
    p.kill()
try:
    ok = url is not None and urlsplit(url).port is not None
except ValueError:
    ok = False
verdict("correct" if ok else "lenient", f"printed address {{url!r}} " + ("parses" if ok else "is not a valid URL"))
""", 12, expect="accept")


# ---------------------------------------------------------------------------------------------- kill trials

KINDS = {
    "cma-es": (["--generations", "60"], None),
    "openai-es": (["--generations", "60", "--optimizer", "openai-es"], None),
    "staged": ([], 'generations = 40\nepochs = 1\nvalidation_epochs = 10\nvalidate_every = 5\n[[stages]]\n'
                   'generations = 15\nscenario = { min_start_distance_gu = 100.0 }\n'),
    "city": (["--generations", "30", "--city"], None),
    "cma-es restart_after=3": ([], 'generations = 60\nepochs = 1\nvalidation_epochs = 10\nvalidate_every = 5\n'
                                   '[optimizer]\nname = "cma-es"\nrestart_after = 3\n'),
}
KILL_BASE = ["--epochs", "1", "--validation-epochs", "10", "--validate-every", "5", "--checkpoint-every", "3",
             "--checkpoint-seconds", "never", "--threads", "1", "--quiet"]


def _kind_argv(kind: str, folder: Path) -> list[str]:
    flags, toml = KINDS[kind]
    if toml is not None:
        cfg = write(folder / "kind.toml", toml)
        return ["evolve", "--config", str(cfg), "--checkpoint-every", "3", "--checkpoint-seconds", "never",
                "--threads", "1", "--quiet"]
    return ["evolve", *flags, *KILL_BASE]


def _rows(run_dir: Path) -> int:
    try:
        return max(0, len((run_dir / "history.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def _tmp_files(run_dir: Path) -> int:
    return sum(1 for p in run_dir.rglob("*") if ".tmp" in p.name)


def kill_trials(ctx: Ctx, n: int, rng: random.Random, log: Callable[[str], None]) -> list[dict]:
    out = []
    for kind in KINDS:
        try:
            out.append(_kill_kind(ctx, kind, n, rng, log))
        except Exception as e:  # a bug of this tool: reported as a failed kind
            out.append({"kind": kind, "trials": 0, "identical": 0, "error": f"{type(e).__name__}: {e}"})
            log(f"  {kind}: {type(e).__name__}: {e}")
    return out


def _kill_kind(ctx: Ctx, kind: str, n: int, rng: random.Random, log: Callable[[str], None]) -> dict:
    folder = ctx.scratch / "kills" / kind.replace(" ", "_").replace("=", "")
    folder.mkdir(parents=True)
    argv = _kind_argv(kind, folder)
    t0 = time.monotonic()
    ref = mav([*argv, "--out", "ref"], folder)
    if ref.rc != 0:
        log(f"  {kind}: the reference run failed: {classify(ref)[1]}")
        return {"kind": kind, "trials": 0, "identical": 0, "error": classify(ref)[1]}
    total = _rows(folder / "ref")
    hist = history_rows_raw(folder / "ref")
    gen_s = (hist[-1] - hist[0]) / max(1, len(hist) - 1) if len(hist) > 1 else 0.05
    row = {"kind": kind, "trials": 0, "identical": 0, "tmp_at_kill": 0, "tmp_after": 0, "kills_at": [],
           "differences": [], "generation_s": round(gen_s, 3)}
    lo, hi = (11, 19) if kind == "staged" else (1, max(1, total - 3))
    for i in range(n):
        d = folder / f"trial{i}"
        for _attempt in range(4):  # a run that ends before the kill is no trial: again, earlier
            shutil.rmtree(d, ignore_errors=True)
            k = rng.randint(lo, hi)
            p = subprocess.Popen([sys.executable, "-m", "mav", *argv, "--out", str(d)], cwd=folder, env=_env(),
                                 stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 preexec_fn=_limit)
            deadline = time.monotonic() + 900
            while p.poll() is None and _rows(d) < k and time.monotonic() < deadline:
                time.sleep(0.002)
            time.sleep(rng.random() * gen_s)  # a random moment within the next generation
            killed = p.poll() is None
            if killed:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            if killed:
                break
            hi = max(lo, min(hi, k) - 2)
        at = _rows(d)
        row["kills_at"].append(at if killed else f"{at} (ended before the kill)")
        row["tmp_at_kill"] += _tmp_files(d)
        res = mav(["evolve", "--resume", str(d), "--threads", "1", "--quiet"], folder)
        row["trials"] += 1
        row["tmp_after"] += _tmp_files(d)
        same, why = same_run(folder / "ref", d) if res.rc == 0 else (False, classify(res)[1])
        same = same and killed
        row["identical"] += same
        if not same:
            row["differences"].append(f"trial {i} (killed after {at} rows): {why or 'the run ended before the kill'}")
    log(f"  {kind}: {row['identical']}/{row['trials']} identical, killed after {row['kills_at']} rows, "
        f"{time.monotonic() - t0:.0f} s")
    return row


# ---------------------------------------------------------------------------------------------- report


def totals(results: list[dict]) -> list[tuple[str, dict]]:
    rows = []
    for area in AREAS:
        rs = [r for r in results if r["area"] == area]
        if rs:
            rows.append((area, {"tried": len(rs), **{o: sum(r["outcome"] == o for r in rs) for o in OUTCOMES}}))
    rows.append(("total", {"tried": len(results), **{o: sum(r["outcome"] == o for r in results) for o in OUTCOMES}}))
    return rows


def render(results, kills, seconds) -> str:
    lines = [f"mav input audit: {len(results)} cases in {seconds:.0f} s", "",
             f"| {'area':<12} | tried | " + " | ".join(OUTCOMES) + " |",
             "|---" * (2 + len(OUTCOMES)) + "|"]
    for area, t in totals(results):
        name = f"**{area}**" if area == "total" else area
        lines.append(f"| {name:<12} | {t['tried']:>5} | " + " | ".join(f"{t[o]:>{len(o)}}" for o in OUTCOMES) + " |")
    odd = [r for r in results if r["outcome"] not in ("clean", "correct")]
    lines += ["", f"not clean or correct: {len(odd)}"]
    for r in sorted(odd, key=lambda r: (-OUTCOMES.index(r["outcome"]) if r["outcome"] in OUTCOMES else -9, r["id"])):
        dfx = f"defect {r['defect']:>2}" if r["defect"] else "held-out "
        lines.append(f"  {r['outcome']:<9} {dfx}  {r['id']}: {r['line'][:160]}")
    if kills:
        lines += ["", "| kill trials | identical / trials | tmp files at kill | tmp files after resume | killed after rows |",
                  "|---|---|---|---|---|"]
        for k in kills:
            if "error" in k:
                lines.append(f"| {k['kind']} | reference failed: {k['error'][:80]} | | | |")
                continue
            lines.append(f"| {k['kind']} | {k['identical']}/{k['trials']} | {k['tmp_at_kill']} | {k['tmp_after']} | "
                         f"{k['kills_at']} |")
            lines += [f"    {x}" for x in k["differences"]]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated areas (or case-id prefixes) to run")
    ap.add_argument("--kills", type=int, default=0, help="SIGKILL + --resume trials per kind (default 0)")
    ap.add_argument("--json", type=Path, help="write every result to this JSON file")
    ap.add_argument("--keep", type=Path, help="keep the scratch folder here (default: a temp dir, removed)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    ap.add_argument("--list", action="store_true", help="list the areas and cases, run nothing")
    ap.add_argument("--all", action="store_true", help="also the extra held-out cases (about 1.5x as long)")
    a = ap.parse_args()
    unknown = EXTRA - {c.id for c in CASES}
    assert not unknown, unknown
    cases = [c for c in CASES if a.all or not c.extra]
    if a.only:
        want = [w.strip() for w in a.only.split(",") if w.strip()]
        cases = [c for c in CASES if (c.area in want and (a.all or not c.extra))
                 or any(c.id.startswith(w) for w in want)]
        if not cases and a.kills == 0:
            ap.error(f"--only {a.only}: no such area or case (areas: {', '.join(AREAS)})")
    if a.list:
        for c in cases:
            print(f"{c.area:<12} {f'd{c.defect:02d}' if c.defect else '   '} {c.id}")
        print(f"{len(cases)} cases")
        return 0

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if a.keep:
        a.keep.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix="audit-", dir=a.keep))
    else:
        scratch = Path(tempfile.mkdtemp(prefix="mav-audit-"))
    ctx = Ctx(scratch, scratch / "fx")
    t0 = time.monotonic()
    results: list[dict] = []
    kills: list[dict] = []
    try:
        LOG.append(log)
        log(f"audit: scratch {scratch}")
        build_fixtures(ctx)
        if a.kills:
            log(f"audit: {a.kills} kill trial(s) per kind")
            kills = kill_trials(ctx, a.kills, random.Random(a.seed), log)
        for i, c in enumerate(cases, 1):
            try:
                r = run_case(c, ctx)
            except Exception as e:  # a bug of this tool or its setup: reported, not counted as an outcome of mav
                r = {"id": c.id, "area": c.area, "defect": c.defect, "outcome": "setup-failed",
                     "line": f"{type(e).__name__}: {e}"[:240], "rc": None, "seconds": 0.0, "output": ""}
            results.append(r)
            log(f"[{i}/{len(cases)}] {r['outcome']:<9} {r['seconds']:>6.1f} s  {c.id}: {r['line'][:100]}")
    finally:
        if not a.keep:
            shutil.rmtree(scratch, ignore_errors=True)
    seconds = time.monotonic() - t0
    print(render(results, kills, seconds))
    bad = [r for r in results if r["outcome"] in BAD or r["outcome"] == "setup-failed"]
    unkilled = [k for k in kills if "error" in k or k["identical"] != k["trials"]]
    if a.json:
        a.json.write_text(json.dumps({"seconds": round(seconds), "totals": dict(totals(results)), "cases": results,
                                      "kills": kills, "passed": not bad and not unkilled}, indent=1))
    return 1 if bad or unkilled else 0


if __name__ == "__main__":
    sys.exit(main())
