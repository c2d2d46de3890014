"""The city studies (docs/model.md §11): a grid over the city's density, swept and reported."""

from __future__ import annotations

from pathlib import Path

import pytest
from distributed import Client

from mav.studies.report import build_report
from mav.studies.sweep import load_study, local_cluster, run_study

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def test_the_city_study_crosses_architectures_densities_and_seeds(tmp_path):
    plan = load_study(STUDIES / "city.toml").plan(tmp_path)
    assert len(plan) == 3 * 4 * 3 and all(p.experiment is not None for p in plan)
    assert sorted({p.experiment.scenario.world.city.density for p in plan}) == [0.0, 0.3, 0.6, 0.9]
    assert {p.experiment.architecture.number for p in plan} == {3, 9, 10}
    assert all("dens" in p.name for p in plan)


@pytest.mark.slow  # a sweep and its report: 5 s
def test_the_quick_city_study_sweeps_and_reports_success_against_density(tmp_path):
    study = load_study(STUDIES / "city-quick.toml")
    with local_cluster(1) as cl, Client(cl) as client:
        result = run_study(study, tmp_path, client)
    assert {r.status for r in result.records} == {"finished"}
    report = build_report(tmp_path)
    assert "fig_city_success_vs_density_arch10.png" in report.files
    assert (report.out_dir / "fig_city_success_vs_density_arch10.png").stat().st_size > 1000
    header = (tmp_path / result.records[0].name / "history.csv").read_text().splitlines()[0]
    assert header.endswith("best_crashes,mean_crashes")
