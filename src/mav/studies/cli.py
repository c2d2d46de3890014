"""`mav sweep` and `mav report`: thin typer commands over ``sweep`` and ``report``."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console, Group
from rich.live import Live
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from mav.evolver.cli import NOTICE
from mav.evolver.stop import StopFlag
from mav.shared.errors import MavError, printable
from mav.shared.files import make_dirs
from mav.shared.waits import long_wait
from mav.studies.sweep import (
    MANIFEST,
    STUDY_COPY,
    TLS_DIR,
    Study,
    SweepStatus,
    jobqueue_cluster,
    load_study,
    local_cluster,
    run_state,
    run_study,
)


class FigureFormat(StrEnum):
    """Figure file formats of mav report."""

    png = "png"
    pdf = "pdf"
    svg = "svg"


console = Console(stderr=True)
out_console = Console()


def _fmt_s(s: float | None) -> str:
    if s is None:
        return "-"
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def _render(st: SweepStatus, name: str, gens: dict[str, int | None]) -> Group:
    total = len(st.records)
    head = Text.assemble(
        (f"{name}: ", "bold"), f"{st.count('finished')}/{total} done, ",
        (f"{len(st.running)} running", "cyan"), ", ",
        (f"{st.count('failed')} failed", "red" if st.count("failed") else ""),
        f", {st.count('pending') + st.count('interrupted')} waiting, ",
        f"elapsed {_fmt_s(time.time() - st.started)}, time left ~{_fmt_s(st.seconds_left)}",
    )
    table = Table(box=None, show_header=False, padding=(0, 2))
    for run, done in sorted(st.running.items())[:12]:
        g = gens.get(run)
        table.add_row(Text(run), f"gen {done}/{g}" if g else f"gen {done}")
    if len(st.running) > 12:
        table.add_row(f"... and {len(st.running) - 12} more", "")
    return Group(head, table)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _client_for(scheduler: str | None, cluster: str | None, workers: int | None, jq: dict[str, Any],
                jobs: int, print_job_script: bool, out_dir: Path) -> tuple[Any, Any, str]:
    """(client, cluster to close or None, description)."""
    from distributed import Client

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None, f"scheduler {scheduler}"
        except (OSError, TimeoutError, ValueError) as e:
            raise MavError(f"cannot connect to the scheduler {scheduler}: {e}") from None
    if cluster is not None:
        if print_job_script:  # only prints: the certificates go to a folder removed at once
            with tempfile.TemporaryDirectory(prefix="mav-tls-") as tmp:
                cl = jobqueue_cluster(cluster, tls_dir=tmp, listen_host="127.0.0.1", **jq)
                try:
                    out_console.print(cl.job_script(), markup=False, highlight=False)
                finally:
                    cl.close()
                    for f in [v for k, v in vars(cl).items() if k.startswith("_job_") and hasattr(v, "close")]:
                        f.close()  # dask-jobqueue's certificate files, before their folder goes
            raise typer.Exit(0)
        submit = {"sge": "qsub", "slurm": "sbatch"}[cluster]
        if shutil.which(submit) is None:
            raise MavError(f"--cluster {cluster}: no {submit} on this machine (run the sweep on a login node)")
        make_dirs(out_dir)
        cl = jobqueue_cluster(cluster, tls_dir=out_dir / TLS_DIR, **jq)
        cl.scale(jobs=jobs)
        return (Client(cl), cl, f"{cluster} x {_plural(jobs, 'job')} of {_plural(jq['cores'], 'worker')}, "
                f"TLS scheduler {cl.scheduler_address}")
    cl = local_cluster(workers)
    n = len(cl.workers)
    return Client(cl), cl, f"local, {n} single-threaded worker{'' if n == 1 else 's'}"


def _starting(scheduler: str | None, cluster: str | None, workers: int | None, jobs: int) -> str:
    """What ``_client_for`` waits for, in words."""
    if scheduler is not None:
        return f"connecting to the Dask scheduler {scheduler}"
    if cluster is not None:
        return f"starting a Dask scheduler for {_plural(jobs, cluster.upper() + ' job')}"
    n = workers or os.cpu_count() or 1
    return f"starting the Dask cluster ({_plural(n, 'local worker')})"


def _check_out_dir(out_dir: Path) -> None:
    """--out must be a study directory, or a new or empty folder (never '.' or a home folder)."""
    if out_dir.exists() and not out_dir.is_dir():
        raise MavError(f"--out {out_dir}: is a file, not a directory")
    if out_dir.is_dir() and not (out_dir / MANIFEST).exists() and not (out_dir / STUDY_COPY).exists():
        try:
            empty = next(out_dir.iterdir(), None) is None
        except OSError as e:
            raise MavError(f"--out {out_dir}: cannot read ({e.strerror or e})") from None
        if not empty:
            raise MavError(f"--out {out_dir}: not empty and not a study directory (no {MANIFEST}): "
                           "choose a new folder")


def sweep_command(
    study_file: Annotated[Path, typer.Argument(metavar="STUDY.toml", help="The study file (see studies/README.md).")],
    out: Annotated[Path | None, typer.Option(help="Study directory (default runs/<study name>).")] = None,
    workers: Annotated[int | None, typer.Option(help="Local workers, one single-threaded process each (default: all cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(help="Use an existing Dask scheduler, e.g. tcp://HOST:8786.")] = None,
    cluster: Annotated[str | None, typer.Option(help=(
        "Submit Dask workers as batch jobs: sge or slurm. The scheduler then listens on the network "
        "with TLS and mutual authentication: fresh certificates for each sweep, in DIR/.dask-tls "
        "(user-only), shared with the jobs through the file system."))] = None,
    queue: Annotated[str | None, typer.Option(help="Batch queue (SGE -q, SLURM -p).")] = None,
    cores: Annotated[int, typer.Option(help="Cores per batch job = single-threaded workers per job.")] = 1,
    memory: Annotated[str, typer.Option(help="Memory per batch job, e.g. 4GB.")] = "2GB",
    walltime: Annotated[str | None, typer.Option(help="Walltime per batch job, e.g. 24:00:00.")] = None,
    jobs: Annotated[int, typer.Option(help="Batch jobs to submit.")] = 1,
    project: Annotated[str | None, typer.Option(help="SGE project / SLURM account.")] = None,
    pe: Annotated[str | None, typer.Option(help="SGE parallel environment (adds '-pe PE CORES').")] = None,
    resource_spec: Annotated[str | None, typer.Option(help="SGE -l resources (default h_vmem=MEMORY).")] = None,
    job_prologue: Annotated[list[str] | None, typer.Option(help="A shell line to run before the worker (repeatable).")] = None,
    interface: Annotated[str | None, typer.Option(help="Network interface the batch scheduler and workers use.")] = None,
    numba_cache_dir: Annotated[Path | None, typer.Option(help="One NUMBA_CACHE_DIR for every worker.")] = None,
    print_job_script: Annotated[bool, typer.Option(help="Print the batch job script and exit.")] = False,
    dry_run: Annotated[bool, typer.Option(help="List the runs and what would happen to each; run nothing.")] = False,
    quiet: Annotated[bool, typer.Option(help="No live display.")] = False,
) -> None:
    """Run every combination of a study grid, each as its own run directory (resumable)."""
    study = load_study(study_file)
    if quiet:
        NOTICE.enabled = False  # no line for a long wait either
    out_dir = out if out is not None else Path("runs") / study.name
    _check_options(scheduler, cluster, workers, jobs, numba_cache_dir,
                   batch_only=[queue, walltime, project, pe, resource_spec, job_prologue, print_job_script])
    plan = study.plan(out_dir)
    if dry_run:
        _print_plan(study, plan)
        return
    if numba_cache_dir is not None:
        numba_cache_dir = numba_cache_dir.absolute()
        os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir)  # inherited by spawned local workers
    jq = dict(queue=queue, cores=cores, memory=memory, walltime=walltime, project=project, pe=pe,
              resource_spec=resource_spec, prologue=job_prologue or [], interface=interface,
              numba_cache_dir=str(numba_cache_dir) if numba_cache_dir else os.environ.get("NUMBA_CACHE_DIR"))
    if cluster is not None and print_job_script:
        _client_for(None, cluster, None, jq, jobs, True, out_dir)
    _check_out_dir(out_dir)
    _run_sweep(study, plan, out_dir, scheduler, cluster, workers, jq, jobs, quiet)


def _check_options(scheduler: str | None, cluster: str | None, workers: int | None, jobs: int,
                   numba_cache_dir: Path | None, *, batch_only: list[Any]) -> None:
    """The option combinations mav sweep refuses (``batch_only``: the values of the batch-job options)."""
    if scheduler is not None and cluster is not None:
        raise MavError("--scheduler and --cluster exclude each other")
    if cluster is None and any(batch_only):
        raise MavError("--queue, --walltime, --project, --pe, --resource-spec, --job-prologue and "
                       "--print-job-script need --cluster sge or --cluster slurm")
    if workers is not None and (scheduler is not None or cluster is not None):
        raise MavError("--workers is for the local cluster (batch jobs: --jobs and --cores)")
    if jobs < 1:
        raise MavError("--jobs must be at least 1")
    if workers is not None and workers < 1:
        raise MavError("--workers must be at least 1 (leave it out for one per core)")
    if numba_cache_dir is not None and numba_cache_dir.exists() and not numba_cache_dir.is_dir():
        raise MavError(f"--numba-cache-dir {numba_cache_dir}: is a file, not a directory")


def _run_sweep(study: Study, plan, out_dir: Path, scheduler: str | None, cluster: str | None,
               workers: int | None, jq: dict[str, Any], jobs: int, quiet: bool) -> None:
    """Run the study on the cluster the options name (started only if runs are left), with the live display."""
    flag = StopFlag(second_aborts=True)
    flag.install()
    gens = {p.name: (p.experiment.generations if p.experiment else None) for p in plan}
    opened: dict[str, Any] = {}

    def connect(n_todo: int) -> tuple[Any, str]:
        console.print(f"[bold]mav sweep[/] {study.name}: {len(plan)} runs, {n_todo} to run, into {escape(str(out_dir))}")
        with long_wait(_starting(scheduler, cluster, workers, jobs)):
            opened["client"], opened["cluster"], desc = _client_for(scheduler, cluster, workers, jq, jobs, False, out_dir)
        console.print(f"cluster: {desc}", markup=False)
        return opened["client"], desc

    t0 = time.perf_counter()
    try:
        with Live(console=console, refresh_per_second=4, transient=False,
                  auto_refresh=not quiet and console.is_terminal) as live:

            def on_update(st: SweepStatus) -> None:
                if not quiet:
                    live.update(_render(st, study.name, gens))

            result = run_study(study, out_dir, None, on_update=on_update, should_stop=flag,
                               cluster_info="nothing to run", connect=connect)
    finally:
        if opened.get("client") is not None:
            opened["client"].close()
        if opened.get("cluster") is not None:
            opened["cluster"].close()
    _summary(result, out_dir, time.perf_counter() - t0, flag)


def _print_plan(study: Study, plan) -> None:
    table = Table(title=f"study {study.name}: {len(plan)} runs")
    for col in ("run", "state", "generations"):
        table.add_column(col)
    for p in plan:
        if p.experiment is None:
            table.add_row(Text(p.name), f"[red]invalid[/]: {escape(str(p.error))}", "-")
            continue
        state, done, problem = run_state(p.run_dir, p.experiment)
        table.add_row(Text(p.name), Text(state + (f": {problem}" if problem else "")), f"{done}/{p.experiment.generations}")
    out_console.print(table)


def _summary(result, out_dir: Path, secs: float, flag: StopFlag) -> None:
    failed = [r for r in result.records if r.status == "failed"]
    n = len(result.records)
    console.print(f"{result.count('finished')}/{n} runs finished, {len(failed)} failed, "
                  f"{result.count('interrupted') + result.count('pending')} not finished ({secs:.1f} s)")
    for r in failed:
        console.print(f"[red]failed[/] {escape(r.name)}: {escape(str(r.error))}", highlight=False, soft_wrap=True)
    out_console.print(f"study: {out_dir}", markup=False)
    out_console.print(f"  report: mav report {out_dir}", markup=False)
    if result.interrupted:
        console.print(f"[yellow]stopped by {flag.signal_name or 'request'}[/]; run the same command to continue")
        raise typer.Exit(130)
    if failed:
        raise typer.Exit(1)


def report_command(
    study_dir: Annotated[Path, typer.Argument(metavar="DIR", help="A study directory written by mav sweep.")],
    estimate: Annotated[list[Path] | None, typer.Option(
        help="Also estimate the wall time of this study file from DIR's measured speed (repeatable).")] = None,
    workers: Annotated[int, typer.Option(help="Single-threaded workers for --estimate.")] = 2,
    fmt: Annotated[FigureFormat, typer.Option("--format", help="Figure file format.")] = FigureFormat.png,
    dpi: Annotated[int, typer.Option(help="Resolution of png figures (dots per inch; 50-1200).")] = 200,
    claims: Annotated[Path | None, typer.Option(metavar="FILE.toml", help="Claims to check besides the paper's (same format as the packaged claims.toml; an id replaces the packaged claim).")] = None,
) -> None:
    """Table II, Figs. 4, 5/6 and 8, the paper's claims checked, fitness curves and a long CSV into DIR/report/
    (and, for a study with a transfer table, each champion flown in 6-DoF)."""
    from mav.studies.report import build_report, estimate_wall_time, load_runs, throughput_rows

    if workers < 1:
        raise MavError("--workers must be at least 1")
    studies = [load_study(p) for p in (estimate or [])]
    rep = build_report(study_dir, fmt=fmt.value, dpi=dpi, claims_file=claims)
    out_console.print(f"report of {rep.runs_used} runs: {rep.out_dir / 'report.md'}", markup=False)
    for f in rep.files:
        out_console.print(f"  {rep.out_dir / f}", markup=False)
    if rep.runs_missing:
        console.print(f"{len(rep.runs_missing)} runs left out (report.md lists them):", markup=False)
        for name, why in rep.runs_missing[:10]:
            console.print(f"  {printable(name)}: {printable(why)}", markup=False, highlight=False)
        if len(rep.runs_missing) > 10:
            console.print(f"  ... and {len(rep.runs_missing) - 10} more", markup=False)
    if studies:
        runs, _ = load_runs(study_dir)
        tp = throughput_rows(runs)
        rates = {(t["scenario"], t["architecture"]): t["late_generations_per_s"] for t in tp}
        step_rates = {(t["scenario"], t["architecture"]): t["agent_steps_per_s"] for t in tp}
        for st in studies:
            e = estimate_wall_time(st, rates, workers=workers, step_rates=step_rates)
            line = (f"estimate {st.name}: {e['runs']} runs, {e['generations']:,} generations, "
                    f"{e['worker_hours']:.1f} worker-hours, {e['wall_hours']:.1f} h on {workers} workers "
                    f"(longest run {e['longest_run_hours']:.1f} h); upper bound (every MAV flies its whole "
                    f"energy) {e['upper_worker_hours']:.0f} worker-hours, {e['upper_wall_hours']:.1f} h")
            if e["missing_rates"]:
                line += f"; no measured speed for {', '.join(f'{k}-arch{a}' for k, a in e['missing_rates'])}"
            out_console.print(line, soft_wrap=True, markup=False)


def register(app: typer.Typer) -> None:
    """Add the study commands to the root app."""
    app.command("sweep")(sweep_command)
    app.command("report")(report_command)
