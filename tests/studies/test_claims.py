"""The paper's claims as data, checked on hand-built run sets."""

from __future__ import annotations

import csv
import io
from types import SimpleNamespace

import numpy as np
import pytest

from mav.shared.errors import MavError
from mav.studies.claims import (
    CSV_COLUMNS,
    Claim,
    RunRecord,
    claims_csv,
    claims_markdown,
    claims_sections,
    default_claims,
    evaluate_claim,
    evaluate_claims,
    load_claims,
    parse_claims,
    permutation_test,
    record_of,
    sign_flip_test,
)

CLAIMS = default_claims()


def _runs(scenario: str, values: dict, *, seeds: int = 8, noise: float = 0.02, optimizer: str = "ga",
          seed: int = 0) -> list[RunRecord]:
    """Runs with success ``values[(arch, speed)]`` (+ uniform noise) for each seed."""
    rng = np.random.default_rng(seed)
    out = []
    for (arch, speed), v in values.items():
        for s in range(seeds):
            x = float(np.clip(v + rng.uniform(-noise, noise), 0, 1))
            out.append(RunRecord(scenario, arch, s, x, speed, optimizer))
    return out


def _cells(side) -> list:
    return [] if isinstance(side, float) else side.cells()


def _levels(claim: Claim, holds: bool) -> dict:
    """Success per cell that makes ``claim`` clearly hold (or clearly fail)."""
    lo, hi, m = claim.lower, claim.higher, claim.margin
    if claim.relation == "close":
        a, b = (0.5, 0.5) if holds else (0.5, min(1.0, 0.5 + m + 0.3))
    elif isinstance(lo, float):
        a, b = lo, (min(1.0, lo + m + 0.3) if holds else max(0.0, lo + m - 0.2))
    elif isinstance(hi, float):
        a, b = (max(0.0, hi - m - 0.3) if holds else min(1.0, hi - m + 0.2)), hi
    else:
        a, b = (0.2, min(1.0, 0.2 + max(m, 0) + 0.3)) if holds else (0.8, 0.2)
    values = {c: a for c in _cells(lo)}
    values.update({c: b for c in _cells(hi)})
    return {(arch, 0.2 if speed is None and claim.scenario == "evasive" else speed): v
            for (arch, speed), v in values.items()}


@pytest.mark.parametrize("claim", CLAIMS, ids=[c.id for c in CLAIMS])
def test_each_packaged_claim_holds_on_runs_that_show_it(claim: Claim) -> None:
    r = evaluate_claim(claim, _runs(claim.scenario, _levels(claim, True)))
    assert r.verdict == "holds", [(p.label, p.verdict, p.p_value) for p in r.parts]
    assert all(p.verdict == "holds" for p in r.parts)


@pytest.mark.parametrize("claim", CLAIMS, ids=[c.id for c in CLAIMS])
def test_each_packaged_claim_fails_on_runs_that_contradict_it(claim: Claim) -> None:
    r = evaluate_claim(claim, _runs(claim.scenario, _levels(claim, False)))
    assert r.verdict == "fails", [(p.label, p.verdict, p.p_reverse) for p in r.parts]


@pytest.mark.parametrize("claim", CLAIMS, ids=[c.id for c in CLAIMS])
def test_each_packaged_claim_is_undecided_on_two_noisy_seeds(claim: Claim) -> None:
    """Two seeds per cell that overlap: no claim can be decided either way."""
    cells = {c for side in (claim.lower, claim.higher) for c in _cells(side)}
    const = [s for s in (claim.lower, claim.higher) if isinstance(s, float)]
    centre = const[0] if const else 0.5
    runs = []
    for arch, speed in cells:
        speed = 0.2 if speed is None and claim.scenario == "evasive" else speed
        for s, v in enumerate((centre - 0.3, centre + 0.3)):
            runs.append(RunRecord(claim.scenario, arch, s, float(np.clip(v, 0, 1)), speed))
    assert evaluate_claim(claim, runs).verdict == "undecided"


def test_packaged_claims_cover_every_scenario_and_quote_the_paper() -> None:
    assert {c.scenario for c in CLAIMS} == {"static", "evasive", "team"}
    assert len({c.id for c in CLAIMS}) == len(CLAIMS)
    assert all(c.quote and c.statement for c in CLAIMS)
    ids = {c.id for c in CLAIMS}
    for wanted in ("static.roll_hurts", "static.hidden_helps_without_memory",
                   "static.discrete_beats_continuous", "static.memory_hurts_with_pitch_or_roll",
                   "evasive.threshold_third_to_half", "evasive.never_at_ms",
                   "team.yaw_only_succeeds", "team.arch5_rarely"):
        assert wanted in ids


def _claim(cid: str) -> Claim:
    return next(c for c in CLAIMS if c.id == cid)


def test_roll_hurts_fails_when_arch5_matches_arch3_and_11_beats_9() -> None:
    """The situation of the static study as run with the paper's GA: the roll claim does not hold."""
    base = {3: 0.80, 4: 0.60, 9: 0.55, 10: 0.05, 5: 0.80, 6: 0.55, 11: 0.85, 12: 0.30}
    r = evaluate_claim(_claim("static.roll_hurts"), _runs("static", {(a, None): v for a, v in base.items()}))
    assert r.verdict != "holds"
    assert r.lower_mean == pytest.approx(np.mean([0.80, 0.55, 0.85, 0.30]), abs=0.02)
    assert r.higher_mean == pytest.approx(np.mean([0.80, 0.60, 0.55, 0.05]), abs=0.02)


def test_hidden_layer_claim_fails_when_9_and_10_score_below_3_and_4() -> None:
    v = {1: 0.5, 7: 0.9, 2: 0.5, 8: 0.9, 3: 0.8, 9: 0.6, 4: 0.7, 10: 0.05, 6: 0.3, 12: 0.6}
    r = evaluate_claim(_claim("static.hidden_helps_without_memory"),
                       _runs("static", {(a, None): x for a, x in v.items()}))
    assert r.verdict == "fails"
    assert [p.verdict for p in r.parts] == ["holds", "holds", "fails", "fails", "holds"]


def test_pairs_claim_with_one_tied_pair_is_undecided() -> None:
    claim = _claim("static.memory_hurts_with_roll")  # 17 < 5, 18 < 6, 23 < 11, 24 < 12
    v = {17: 0.2, 5: 0.8, 18: 0.1, 6: 0.5, 23: 0.2, 11: 0.7, 24: 0.4, 12: 0.4}
    r = evaluate_claim(claim, _runs("static", {(a, None): x for a, x in v.items()}))
    assert [p.verdict for p in r.parts] == ["holds", "holds", "holds", "undecided"]
    assert r.verdict == "undecided"


def test_evasive_speeds_are_matched_as_fractions() -> None:
    """"1/3" in the claims file selects runs at 0.333 and at 1/3."""
    claim = _claim("evasive.threshold_third_to_half")
    runs = _runs("evasive", {(5, 0.333): 0.8, (11, 1 / 3): 0.7, (5, 0.5): 0.2, (11, 0.5): 0.3})
    r = evaluate_claim(claim, runs)
    assert r.verdict == "holds"
    assert [p.label for p in r.parts] == ["5@1/2 vs 5@1/3", "11@1/2 vs 11@1/3"]


def test_never_at_ms_is_an_absolute_claim() -> None:
    claim = _claim("evasive.never_at_ms")
    zero = _runs("evasive", {(5, 1.0): 0.0, (11, 1.0): 0.01}, seeds=5, noise=0.0)
    assert evaluate_claim(claim, zero).verdict == "holds"
    assert evaluate_claim(claim, zero).p_value == pytest.approx(1 / 32)  # exact sign-flip, 5 seeds
    some = _runs("evasive", {(5, 1.0): 0.0, (11, 1.0): 0.3}, seeds=5)
    assert evaluate_claim(claim, some).verdict == "fails"


def test_exact_permutation_p_values() -> None:
    rng = np.random.default_rng(0)
    t = permutation_test([np.zeros(3)], [np.ones(3)], rng=rng)
    assert t.exact and t.p == pytest.approx(1 / 20) and t.p_reverse == 1.0
    t = permutation_test([np.zeros(4)], [np.ones(4)], rng=rng)
    assert t.p == pytest.approx(1 / 70)
    t = permutation_test([np.zeros(2)], [np.ones(2)], rng=rng)
    assert t.p == pytest.approx(1 / 6)  # two seeds can never reach 0.05
    tie = permutation_test([np.zeros(3)], [np.zeros(3)], rng=rng)
    assert tie.d == 0 and tie.p == 1.0 and tie.p_reverse == 1.0
    flip = sign_flip_test([np.full(4, -0.1)], rng=rng)
    assert flip.exact and flip.p == 1.0 and flip.p_reverse == pytest.approx(1 / 16)


def test_monte_carlo_p_value_is_deterministic_and_near_the_exact_one() -> None:
    lo, hi = [np.array([0.1, 0.3, 0.2, 0.5, 0.4])], [np.array([0.35, 0.6, 0.5, 0.45, 0.7])]
    exact = permutation_test(lo, hi, rng=np.random.default_rng(0))
    mc1 = permutation_test(lo, hi, rng=np.random.default_rng(7), resamples=200)
    mc2 = permutation_test(lo, hi, rng=np.random.default_rng(7), resamples=200)
    assert exact.exact and not mc1.exact
    assert mc1 == mc2
    assert mc1.p == pytest.approx(exact.p, abs=0.05)


def test_evaluation_is_deterministic() -> None:
    runs = _runs("static", {(a, None): (0.8 if a % 2 else 0.5) for a in range(1, 25)}, noise=0.3, seeds=5)
    a = claims_csv(evaluate_claims(CLAIMS, runs))
    b = claims_csv(evaluate_claims(CLAIMS, runs))
    assert a == b
    assert claims_csv(evaluate_claims(CLAIMS, runs, seed=1)) != a  # Monte Carlo draws do depend on it


def test_claims_are_given_per_optimizer() -> None:
    claim = [_claim("static.roll_hurts")]
    ga = _runs("static", {(a, None): (0.2 if a in (5, 6, 11, 12) else 0.8) for a in (3, 4, 5, 6, 9, 10, 11, 12)})
    cma = _runs("static", {(a, None): (0.9 if a in (5, 6, 11, 12) else 0.5) for a in (3, 4, 5, 6, 9, 10, 11, 12)},
                optimizer="cmaes")
    results = evaluate_claims(claim, ga + cma)
    assert [(r.optimizer, r.verdict) for r in results] == [("cmaes", "fails"), ("ga", "holds")]
    md = claims_markdown(results)
    assert "### Optimizer cmaes" in md and "### Optimizer ga" in md


def test_claims_of_other_scenarios_are_left_out_and_missing_runs_are_untested() -> None:
    runs = _runs("static", {(1, None): 0.9, (5, None): 0.6})
    results = evaluate_claims(CLAIMS, runs)
    assert {r.claim.scenario for r in results} == {"static"}
    by = {r.claim.id: r.verdict for r in results}
    assert by["static.roll_hurts"] == "untested"
    assert by["static.yaw_only_succeeds"] == "undecided"  # 1 holds, 2, 7, 8 have no runs
    assert "Untested" in claims_markdown(results)


def test_csv_has_a_row_per_claim_with_the_figures() -> None:
    runs = _runs("static", {(a, None): 0.5 for a in range(1, 25)})
    _, text, md = claims_sections(runs)
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0]) == CSV_COLUMNS
    assert len(rows) == sum(c.scenario == "static" for c in CLAIMS)
    row = next(r for r in rows if r["claim"] == "static.roll_hurts")
    assert row["lower"] == "5, 6, 11, 12" and row["higher"] == "3, 4, 9, 10"
    assert row["lower_runs"] == "32" and row["seeds_per_cell"] == "8"
    assert row["verdict"] in ("undecided", "fails", "holds")
    assert md.startswith("## Claims")


def test_record_of_reads_report_run_data() -> None:
    exp = SimpleNamespace(seed=3, scenario=SimpleNamespace(kind="evasive", target_speed_fraction=0.5))
    run = SimpleNamespace(params={"scenario": "evasive", "architecture": 11, "seed": 3,
                                  "target_speed_fraction": 0.5, "optimizer": "cmaes", "reading": "a"},
                          exp=exp, success=0.4, arch=11)
    assert record_of(run) == RunRecord("evasive", 11, 3, 0.4, 0.5, "cmaes", "reading=a")


# --- claims files ------------------------------------------------------------------------------

GOOD = """
[[claims]]
id = "static.roll_hurts"
scenario = "static"
statement = "mine"
lower = { arch = [5] }
higher = { arch = [3] }

[[claims]]
id = "user.new"
scenario = "evasive"
statement = "fast is hard"
kind = "pairs"
lower = { arch = [5], target_speed_fraction = [1] }
higher = { arch = [5], target_speed_fraction = ["1/5"] }
"""


def test_user_claims_extend_and_replace_the_packaged_ones(tmp_path) -> None:
    f = tmp_path / "claims.toml"
    f.write_text(GOOD)
    claims = load_claims(f)
    assert len(claims) == len(CLAIMS) + 1
    assert next(c for c in claims if c.id == "static.roll_hurts").statement == "mine"
    assert claims[-1].id == "user.new"
    assert [c.id for c in load_claims(f, defaults=False)] == ["static.roll_hurts", "user.new"]


@pytest.mark.parametrize(("text", "says"), [
    ("[[claims]\n", "cannot parse"),
    (GOOD.replace('statement = "mine"', 'statment = "mine"'), "claim 'static.roll_hurts': statement: Field required"),
    (GOOD.replace("arch = [5] }\nhigher", "arch = [25] }\nhigher"), "architecture 25 does not exist"),
    (GOOD.replace('kind = "pairs"\nlower = { arch = [5]', 'kind = "pairs"\nlower = { arch = [5, 11]'),
     "pairs need as many cells"),
    (GOOD.replace('"user.new"', '"static.roll_hurts"'), "given twice"),
    (GOOD.replace("higher = { arch = [3] }", "higher = 1.5"), "success rate in [0, 1]"),
    (GOOD.replace('["1/5"]', '["a/5"]'), "not a number or a fraction"),
    (GOOD.replace('statement = "mine"', 'statement = "mine"\nrelation = "close"'), "needs a margin"),
    ("claims = 3", "claims"),
], ids=["toml", "field", "arch", "pairs", "duplicate", "rate", "fraction", "close", "shape"])
def test_a_bad_claims_file_is_a_one_line_error(tmp_path, text: str, says: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(MavError) as e:
        load_claims(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg and says in msg


def test_a_missing_claims_file_is_a_one_line_error(tmp_path) -> None:
    with pytest.raises(MavError, match="no such file"):
        load_claims(tmp_path / "nope.toml")


def test_parse_claims_accepts_the_documented_forms() -> None:
    (c,) = parse_claims('[[claims]]\nid = "x"\nscenario = "team"\nstatement = "s"\nkind = "pairs"\n'
                        'lower = { arch = [5] }\nhigher = 0.25\n')
    assert c.higher == 0.25 and c.lower.cells() == [(5, None)]
