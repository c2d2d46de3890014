"""`mav sweep` and `mav report` (issue 5): thin typer commands over ``study`` and ``report``."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from mav.evolver.stop import StopFlag
from mav.evolver.study import (
    Study,
    SweepStatus,
    jobqueue_cluster,
    load_study,
    local_cluster,
    run_state,
    run_study,
)
from mav.shared.errors import MavError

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
        table.add_row(run, f"gen {done}/{g}" if g else f"gen {done}")
    if len(st.running) > 12:
        table.add_row(f"... and {len(st.running) - 12} more", "")
    return Group(head, table)


def _client_for(scheduler: str | None, cluster: str | None, workers: int | None, jq: dict[str, Any],
                jobs: int, print_job_script: bool) -> tuple[Any, Any, str]:
    """(client, cluster to close or None, description)."""
    from distributed import Client

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None, f"scheduler {scheduler}"
        except (OSError, TimeoutError, ValueError) as e:
            raise MavError(f"cannot connect to the scheduler {scheduler}: {e}") from None
    if cluster is not None:
        cl = jobqueue_cluster(cluster, **jq)
        if print_job_script:
            out_console.print(cl.job_script(), markup=False, highlight=False)
            cl.close()
            raise typer.Exit(0)
        submit = {"sge": "qsub", "slurm": "sbatch"}[cluster]
        if shutil.which(submit) is None:
            cl.close()
            raise MavError(f"--cluster {cluster}: no {submit} on this machine (run the sweep on a login node)")
        cl.scale(jobs=jobs)
        return Client(cl), cl, f"{cluster} x {jobs} jobs of {jq['cores']} workers"
    cl = local_cluster(workers)
    return Client(cl), cl, f"local, {len(cl.workers)} single-threaded workers"


def sweep_command(
    study_file: Annotated[Path, typer.Argument(metavar="STUDY.toml", help="The study file (see studies/README.md).")],
    out: Annotated[Path | None, typer.Option(help="Study directory (default runs/<study name>).")] = None,
    workers: Annotated[int | None, typer.Option(help="Local workers, one single-threaded process each (default: all cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(help="Use an existing Dask scheduler, e.g. tcp://HOST:8786.")] = None,
    cluster: Annotated[str | None, typer.Option(help="Submit Dask workers as batch jobs: sge or slurm.")] = None,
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
    out_dir = out if out is not None else Path("runs") / study.name
    if scheduler is not None and cluster is not None:
        raise MavError("--scheduler and --cluster exclude each other")
    if cluster is None and (queue or walltime or project or pe or resource_spec or job_prologue or print_job_script):
        raise MavError("--queue, --walltime, --project, --pe, --resource-spec, --job-prologue and "
                       "--print-job-script need --cluster sge or --cluster slurm")
    if workers is not None and (scheduler is not None or cluster is not None):
        raise MavError("--workers is for the local cluster (batch jobs: --jobs and --cores)")
    if jobs < 1:
        raise MavError("--jobs must be at least 1")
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
        _client_for(None, cluster, None, jq, jobs, True)
    todo = [p for p in plan if p.experiment is not None and run_state(p.run_dir, p.experiment)[0] != "finished"]
    flag = StopFlag(second_aborts=True)
    flag.install()
    gens = {p.name: (p.experiment.generations if p.experiment else None) for p in plan}
    client = cl = None
    desc = "nothing to run"
    t0 = time.perf_counter()
    try:
        if todo:
            console.print(f"[bold]mav sweep[/] {study.name}: {len(plan)} runs, {len(todo)} to run, into {out_dir}")
            client, cl, desc = _client_for(scheduler, cluster, workers, jq, jobs, False)
            console.print(f"cluster: {desc}")
        with Live(console=console, refresh_per_second=4, transient=False,
                  auto_refresh=not quiet and console.is_terminal) as live:

            def on_update(st: SweepStatus) -> None:
                if not quiet:
                    live.update(_render(st, study.name, gens))

            result = run_study(study, out_dir, client, on_update=on_update, should_stop=flag, cluster_info=desc)
    finally:
        if client is not None:
            client.close()
        if cl is not None:
            cl.close()
    _summary(result, out_dir, time.perf_counter() - t0, flag)


def _print_plan(study: Study, plan) -> None:
    table = Table(title=f"study {study.name}: {len(plan)} runs")
    for col in ("run", "state", "generations"):
        table.add_column(col)
    for p in plan:
        if p.experiment is None:
            table.add_row(p.name, f"[red]invalid[/]: {p.error}", "-")
            continue
        state, done, problem = run_state(p.run_dir, p.experiment)
        table.add_row(p.name, state + (f": {problem}" if problem else ""), f"{done}/{p.experiment.generations}")
    out_console.print(table)


def _summary(result, out_dir: Path, secs: float, flag: StopFlag) -> None:
    failed = [r for r in result.records if r.status == "failed"]
    n = len(result.records)
    console.print(f"{result.count('finished')}/{n} runs finished, {len(failed)} failed, "
                  f"{result.count('interrupted') + result.count('pending')} not finished ({secs:.1f} s)")
    for r in failed:
        console.print(f"[red]failed[/] {r.name}: {r.error}", highlight=False, soft_wrap=True)
    out_console.print(f"study: {out_dir}")
    out_console.print(f"  report: mav report {out_dir}")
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
) -> None:
    """Table II, Figs. 4, 5/6 and 8 and fitness curves into DIR/report/ (written atomically)."""
    from mav.evolver.report import build_report, estimate_wall_time, load_runs, throughput_rows

    if workers < 1:
        raise MavError("--workers must be at least 1")
    studies = [load_study(p) for p in (estimate or [])]
    rep = build_report(study_dir)
    out_console.print(f"report of {rep.runs_used} runs: {rep.out_dir / 'report.md'}")
    for f in rep.files:
        out_console.print(f"  {rep.out_dir / f}")
    if rep.runs_missing:
        console.print(f"{len(rep.runs_missing)} runs left out (not finished or failed): see report.md")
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
            out_console.print(line, soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add the study commands to the root app."""
    app.command("sweep")(sweep_command)
    app.command("report")(report_command)
