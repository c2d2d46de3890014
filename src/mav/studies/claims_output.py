"""The claims' output (mav.studies.claims): ``claims.csv``, the Markdown section, and with reading
axes (docs/model.md §10.8) the verdicts per reading side by side (``readings.md``, ``readings.csv``)."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence

from mav.studies.claims_eval import ClaimResult, _side_cells, _side_label
from mav.studies.claims_spec import ALPHA, CSV_COLUMNS, DEFAULT_READING, VERDICTS, Side
from mav.studies.markdown import md_text

# ---------------------------------------------------------------------------------------------
# Output


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.1f}%"


def _p(x: float) -> str:
    return "-" if math.isnan(x) else (f"{x:.4f}" if x >= 1e-4 else f"{x:.1e}")


def _side_text(side: Side) -> str:
    return _side_label(_side_cells(side))


def _side_md(side: Side, mean: float) -> str:
    return _side_text(side) if isinstance(side, float) else f"{_side_text(side)}: {_pct(mean)}"


def _detail(r: ClaimResult) -> str:
    if len(r.parts) == 1 and r.claim.kind == "mean":
        return ""
    return "; ".join(f"{p.label}: {_pct(p.lower_mean)} vs {_pct(p.higher_mean)}, p {_p(p.p_value)}, {p.verdict}"
                     for p in r.parts)


def _seeds_text(r: ClaimResult) -> str:
    seeds = [s for p in r.parts for s in p.seeds]
    return f"{min(seeds)}" if min(seeds) == max(seeds) else f"{min(seeds)}-{max(seeds)}"


def claims_csv(results: Sequence[ClaimResult]) -> str:
    """``claims.csv``: one row per claim and (optimizer, variant); success as fractions (0-1)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in results:
        c = r.claim
        w.writerow({
            "optimizer": r.optimizer, "variant": r.variant, "reading": r.reading, "scenario": c.scenario,
            "claim": c.id,
            "statement": c.statement, "kind": c.kind, "relation": c.relation, "margin": repr(c.margin),
            "lower": _side_text(c.lower), "lower_mean": repr(r.lower_mean), "lower_runs": r.lower_runs,
            "higher": _side_text(c.higher), "higher_mean": repr(r.higher_mean),
            "higher_runs": r.higher_runs, "seeds_per_cell": _seeds_text(r),
            "difference": repr(r.higher_mean - r.lower_mean), "p_value": repr(r.p_value),
            "p_reverse": repr(r.p_reverse), "parts": len(r.parts),
            "parts_holding": sum(p.verdict == "holds" for p in r.parts),
            "parts_failing": sum(p.verdict == "fails" for p in r.parts),
            "verdict": r.verdict, "detail": _detail(r), "quote": c.quote,
        })
    return buf.getvalue()


def _open_parts(results: Sequence[ClaimResult]) -> list[str]:
    """A line per pair claim with parts that do not hold: those parts and their figures."""
    lines = []
    for r in results:
        if len(r.parts) < 2 or r.verdict == "holds":
            continue
        bad = [f"{p.label}: {_pct(p.lower_mean)} vs {_pct(p.higher_mean)} ({p.verdict})"
               for p in r.parts if p.verdict != "holds"]
        lines.append(f"- {md_text(r.claim.id)}, the parts that do not hold: " + "; ".join(bad) + ".")
    return [*lines, ""] if lines else []


def _summary(results: Sequence[ClaimResult]) -> str:
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    return ", ".join(f"{n} {v}" for v, n in counts.items() if n)


def claims_markdown(results: Sequence[ClaimResult], *, alpha: float = ALPHA, heading: str = "##") -> str:
    """The report's "Claims" section (Markdown)."""
    lines = [f"{heading} Claims", "",
             "The paper's qualitative findings (section III) as comparisons of the champions' mean "
             "validation success over seeds (a side's mean is the mean of its architectures' means). "
             f"p: one-sided permutation test over seeds (sign-flip test against a constant), largest "
             f"over the parts of a claim. **holds**: every part in the claimed direction with p < {alpha:g}; "
             f"**fails**: a part in the opposite direction with p < {alpha:g} for that direction; "
             "**undecided** otherwise; **untested**: the study has no runs for it. "
             "Parts are written lower vs higher. `claims.csv` has every figure, the parts of pair "
             "claims and the paper's words.", ""]
    groups: dict[tuple[str, str], list[ClaimResult]] = {}
    for r in results:
        groups.setdefault((r.optimizer, r.variant), []).append(r)
    for (opt, variant), rs in groups.items():
        if len(groups) > 1:
            lines += [f"{heading}# Optimizer {md_text(opt)}" + (f", {md_text(variant)}" if variant else ""), ""]
        lines.append(f"{_summary(rs)}.")
        lines.append("")
        tested = [r for r in rs if r.verdict != "untested"]
        if tested:
            lines += ["| claim | statement | lower side | higher side | seeds per cell | parts holding | p | verdict |",
                      "|---|---|---|---|---:|---:|---:|---|"]
            for r in tested:
                c = r.claim
                lines.append(
                    f"| {md_text(c.id)} | {md_text(c.statement)} | {_side_md(c.lower, r.lower_mean)} | "
                    f"{_side_md(c.higher, r.higher_mean)} | {_seeds_text(r)} | "
                    f"{sum(p.verdict == 'holds' for p in r.parts)}/{len(r.parts)} | {_p(r.p_value)} | "
                    f"**{r.verdict}** |")
            lines.append("")
            lines += _open_parts(tested)
        untested = [r.claim.id for r in rs if r.verdict == "untested"]
        if untested:
            lines += ["Untested (no runs of the architectures or speeds they compare): "
                      + ", ".join(map(md_text, untested)) + ".", ""]
    if not results:
        lines += ["No claim concerns the scenarios of this study.", ""]
    return "\n".join(lines)


def reading_study(results: Sequence[ClaimResult]) -> bool:
    """Whether the results compare readings: some group has a reading other than the default."""
    return any(r.reading != DEFAULT_READING for r in results)


def _reading_columns(results: Sequence[ClaimResult]) -> dict[str, list[tuple[str, str]]]:
    """optimizer -> its groups as (variant, column label), the default reading first: the label
    is the reading, with the variant when two groups of the optimizer share a reading."""
    out: dict[str, list[tuple[str, str]]] = {}
    for r in results:
        cols = out.setdefault(r.optimizer, [])
        if r.variant not in [v for v, _ in cols]:
            cols.append((r.variant, r.reading))
    for opt, cols in out.items():
        readings = [lab for _, lab in cols]
        out[opt] = [(v, lab if readings.count(lab) == 1 else f"{lab} ({v})")
                    for v, lab in sorted(cols, key=lambda c: (c[1] != DEFAULT_READING, c[1], c[0]))]
    return out


def _pivot(results: Sequence[ClaimResult]):
    """(optimizer, columns, claims in order, (claim id, variant) -> result) of the results."""
    by = {(r.claim.id, r.optimizer, r.variant): r for r in results}
    for opt, cols in _reading_columns(results).items():
        claims = list(dict.fromkeys(r.claim.id for r in results if r.optimizer == opt))
        yield opt, cols, claims, {(c, v): by[(c, opt, v)] for c in claims for v, _ in cols if (c, opt, v) in by}


def readings_csv(results: Sequence[ClaimResult]) -> str:
    """``readings.csv``: one row per optimizer and claim, one verdict column per reading (empty
    where that optimizer has no runs of the reading)."""
    pivots = list(_pivot(results))
    labels = list(dict.fromkeys(lab for _, cols, _, _ in pivots for _, lab in cols))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["optimizer", "claim", "statement", *labels])
    for opt, cols, claims, cell in pivots:
        by_label = {lab: v for v, lab in cols}
        for c in claims:
            first = next(cell[(c, v)] for v, _ in cols if (c, v) in cell)
            w.writerow([opt, c, first.claim.statement,
                        *(cell[(c, by_label[lab])].verdict if (c, by_label.get(lab)) in cell else ""
                          for lab in labels)])
    return buf.getvalue()


def readings_markdown(results: Sequence[ClaimResult], *, heading: str = "##") -> str:
    """The report's "Readings" section: which reading (docs/model.md §10.8) upholds which claims."""
    lines = [f"{heading} Readings", "",
             "The claims per reading of the paper's open choices (docs/model.md §10.8): one column per "
             "reading, named by the fields it changes from the default; each cell is the claim's verdict "
             "on that reading's runs, with the two sides' mean success (lower / higher). The last row counts "
             "the claims each reading upholds and fails, of those it tests. `readings.csv` has the verdicts, "
             "`claims.csv` every figure.", ""]
    for opt, cols, claims, cell in _pivot(results):
        if len(_reading_columns(results)) > 1:
            lines += [f"{heading}# Optimizer {md_text(opt)}", ""]
        never = [c for c in claims if all(cell[(c, v)].verdict == "untested" for v, _ in cols if (c, v) in cell)]
        lines += ["| claim | " + " | ".join(md_text(lab) for _, lab in cols) + " |",
                  "|---|" + "---|" * len(cols)]
        for c in claims:
            if c in never:
                continue
            lines.append(f"| {md_text(c)} | " + " | ".join(_reading_cell(cell.get((c, v))) for v, _ in cols) + " |")
        counts = []
        for v, _ in cols:
            rs = [cell[(c, v)] for c in claims if (c, v) in cell and cell[(c, v)].verdict != "untested"]
            counts.append(f"{sum(r.verdict == 'holds' for r in rs)} hold, {sum(r.verdict == 'fails' for r in rs)} "
                          f"fail of {len(rs)}")
        lines += ["| **claims held** | " + " | ".join(counts) + " |", ""]
        if never:
            lines += ["Untested in every reading (no runs of the architectures they compare): "
                      + ", ".join(map(md_text, never)) + ".", ""]
    return "\n".join(lines)


def _reading_cell(r: ClaimResult | None) -> str:
    """A claim's cell of the readings table: its verdict (held in bold) and the two sides' figures."""
    if r is None or r.verdict == "untested":
        return "untested" if r is not None else ""
    verdict = f"**{r.verdict}**" if r.verdict == "holds" else r.verdict
    return f"{verdict} {_figure(r.claim.lower, r.lower_mean)} / {_figure(r.claim.higher, r.higher_mean)}"


def _figure(side: Side, mean: float) -> str:
    """A side's figure in a readings cell: its mean success, or the constant it is compared with."""
    return f"{100 * float(side):g}%" if isinstance(side, float) else _pct(mean)
