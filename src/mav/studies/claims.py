"""The paper's qualitative findings (section III), checked on a study's runs.

A claim compares the champions' validation success of two sides, each either a selection of
runs (architectures, and for the evasive scenario target speeds) or a constant success rate:

- ``kind = "mean"``: one comparison of the two sides' means (a side's mean is the mean over its
  cells of each cell's mean over seeds; a cell is one architecture at one target speed);
- ``kind = "pairs"``: the i-th cell of one side against the i-th cell of the other (or each cell
  against the constant); every pair must hold;
- ``relation = "below"``: lower + margin < higher (a negative margin reads "not worse than");
  ``relation = "close"``: the two sides differ by less than ``margin``.

Each directional comparison gets a one-sided permutation test over seeds: runs are exchanged
between the cells (within matched cells when both sides have as many cells, the i-th with the
i-th; across all cells otherwise), after adding the margin to the lower side. Against a constant
it is a sign-flip test of each run's distance to the constant. The test is exact when there are at
most ``resamples`` rearrangements, otherwise Monte Carlo with ``resamples`` draws from a generator
seeded by (seed, claim id, part, test), so p-values are reproducible.

Verdict of one comparison, with ``d`` = higher - lower - margin and ``alpha`` (default 0.05):
**holds** when d > 0 and p < alpha; **fails** when d < 0 and the reverse p (the test of the
opposite direction) < alpha; **undecided** otherwise. A "close" comparison is the two directional
tests with margin -margin (both must hold; either failing fails). A claim **holds** when every
part holds, **fails** when any tested part fails, is **untested** when no part has runs, and is
**undecided** otherwise (including parts without runs). Its p-value is the largest of its parts'
(an intersection-union test: no correction for the number of parts is needed).

Runs are grouped by optimiser and variant (the grid's other parameters), so a study with reading
axes (docs/model.md §10.8) has its claims checked per reading; :func:`readings_markdown` and
:func:`readings_csv` then pivot the verdicts into one column per reading.

Entry point: :func:`claims_sections` (runs -> the results, ``claims.csv`` text and a Markdown
section). The parts, one file each: the claims file and the runs a claim reads (``claims_spec``),
the statistics (``claims_stats``), the evaluation (``claims_eval``) and the output
(``claims_output``); this module re-exports their public names.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mav.studies.claims_eval import (  # noqa: F401  (re-exported: the claims' API is this module)
    ClaimResult,
    PartResult,
    evaluate_claim,
    evaluate_claims,
)
from mav.studies.claims_output import (  # noqa: F401  (re-exported)
    claims_csv,
    claims_markdown,
    reading_study,
    readings_csv,
    readings_markdown,
)
from mav.studies.claims_spec import (  # noqa: F401  (re-exported)
    ALPHA,
    CSV_COLUMNS,
    DEFAULT_READING,
    RESAMPLES,
    SPEED_TOLERANCE,
    VERDICTS,
    Claim,
    ClaimsFile,
    RunRecord,
    Selector,
    default_claims,
    load_claims,
    parse_claims,
    reading_label,
    record_of,
)
from mav.studies.claims_stats import Comparison, permutation_test, sign_flip_test  # noqa: F401  (re-exported)


def claims_sections(runs: Iterable[Any], *, claims_file: Path | str | None = None,
                    alpha: float = ALPHA, seed: int = 0) -> tuple[list[ClaimResult], str, str]:
    """(results, ``claims.csv`` text, Markdown "Claims" section) for a study's runs: RunRecords
    or `mav report`'s RunData; ``claims_file`` adds to (or replaces by id) the packaged claims."""
    results = evaluate_claims(load_claims(claims_file), runs, alpha=alpha, seed=seed)
    return results, claims_csv(results), claims_markdown(results, alpha=alpha)

