"""Property tests of the config and individual loaders (hypothesis).

Any value in any field either loads and writes back identically (the written document reads back
to the same experiment or individual, and writes the same bytes again), or is a one-line MavError:
never a traceback, never another exception type.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mav.evolver.experiment_options import build_experiment, read_config_file
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.errors import MavError
from mav.shared.individual import make_individual, parse_individual

DATA = Path(__file__).resolve().parents[2] / "src" / "mav" / "shared" / "data"

# JSON-like values of every kind, the awkward ones included
scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, 1, -1, 0.0, 1e308, 2**63, "never"]),
    st.text(max_size=8), st.sampled_from(["static", "evasive", "team", "discrete", "continuous", "1.5", "inf"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                         st.dictionaries(st.text(max_size=5), inner, max_size=3)),
                      max_leaves=6)


def _paths(doc, prefix=()):
    """Every (path) to a field of a nested dict, lists of numbers counted as one field each 3rd item."""
    for k, v in doc.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))
        elif isinstance(v, list) and v:
            yield (*prefix, k, 0)
            yield (*prefix, k, len(v) - 1)


def _set(doc, path, value):
    doc = json.loads(json.dumps(doc))
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return doc


BASE_CONFIGS = [
    Experiment().model_dump(mode="json"),
    Experiment(scenario=Scenario(kind="team"), architecture=Architecture.from_number(14),
               checkpoint_every_seconds="never").model_dump(mode="json"),
    {"generations": 5, "scenario": {"kind": "evasive"}},
]
CONFIG_PATHS = sorted({p for doc in BASE_CONFIGS for p in _paths(doc)}, key=str)


def _one_line(err: MavError) -> None:
    text = str(err)
    assert text and "\n" not in text and "Traceback" not in text, text


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(range(len(BASE_CONFIGS))), st.data(), values)
def test_any_config_value_loads_and_writes_back_identically_or_is_one_line_error(tmp_path, which, data, value):
    base = BASE_CONFIGS[which]
    paths = [p for p in CONFIG_PATHS if _has(base, p[:-1])]
    path = data.draw(st.sampled_from(paths))
    doc = _set(base, path, value)
    f = tmp_path / "exp.json"
    f.write_text(json.dumps(doc))  # Infinity and NaN as JSON allows them
    try:
        exp = build_experiment(read_config_file(f))
    except MavError as e:
        _one_line(e)
        return
    written = exp.model_dump_json(indent=1)
    f.write_text(written)
    again = build_experiment(read_config_file(f))
    assert again == exp
    assert again.model_dump_json(indent=1) == written


def _has(doc, path):
    node = doc
    for p in path:
        if not isinstance(node, dict) or p not in node:
            return False
        node = node[p]
    return isinstance(node, dict)


def _champion_doc() -> dict:
    return json.loads((DATA / "evolved_team_arch1.json").read_text())


CHAMPION = _champion_doc()
SMALL = json.loads(make_individual(Experiment(architecture=Architecture.from_number(1)),
                                   [0.5] * Experiment(architecture=Architecture.from_number(1)).genome_length,
                                   generation=3, fitness=1.0, successes=1).model_dump_json())
INDIVIDUAL_PATHS = {id(d): [p for p in _paths(d)] for d in (CHAMPION, SMALL)}


@settings(max_examples=400, deadline=None)
@given(st.sampled_from([CHAMPION, SMALL]), st.data(), values)
def test_any_individual_value_loads_and_writes_back_identically_or_is_one_line_error(doc, data, value):
    path = data.draw(st.sampled_from(INDIVIDUAL_PATHS[id(doc)]))
    text = json.dumps(_set(doc, path, value))
    try:
        ind = parse_individual(text, "x.json")
    except MavError as e:
        _one_line(e)
        return
    written = ind.model_dump_json(indent=1)
    again = parse_individual(written, "y.json")
    assert again == ind
    assert again.model_dump_json(indent=1) == written


@pytest.mark.parametrize("text", ["", "{", "[]", "null", "1e999", '"x"', "[" * 100_000, '{"format": ' * 50_000])
def test_malformed_individual_documents_are_one_line_errors(text):
    with pytest.raises(MavError) as e:
        parse_individual(text, "x.json")
    _one_line(e.value)
