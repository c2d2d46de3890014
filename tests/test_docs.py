"""The documents the project ships: every citation of docs/model.md resolves, CITATION.cff and LICENSE
are well formed and agree with pyproject.toml."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "docs" / "model.md"
# Where citations live: the package, the tests and the READMEs.
CITING = [*sorted((ROOT / "src").rglob("*.py")), *sorted((ROOT / "tests").rglob("*.py")),
          ROOT / "README.md", ROOT / "studies" / "README.md", ROOT / "saved_individuals" / "README.md"]
# "docs/model.md §6.2", "docs/model.md §2, §3", "docs/model.md §4.2-§4.3": every number has a "§".
DOC_CITATION = re.compile(r"docs/model\.md ((?:§\d+(?:\.\d+)?)(?:(?:, | and | or |-)§\d+(?:\.\d+)?)*)")
SECTION_NUMBER = re.compile(r"§(\d+(?:\.\d+)?)")
HEADING = re.compile(r"^#{1,6} (\d+(?:\.\d+)*) \S", re.MULTILINE)


def _sections() -> set[str]:
    return set(HEADING.findall(MODEL.read_text(encoding="utf-8")))


def _citations() -> list[tuple[str, int, str]]:
    """(file, line, section) for every section a docs/model.md citation names."""
    out = []
    for path in CITING:
        if not path.is_file():
            continue
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for m in DOC_CITATION.finditer(line):
                for num in SECTION_NUMBER.findall(m.group(1)):
                    out.append((path.relative_to(ROOT).as_posix(), i, num))
    return out


def test_model_doc_has_the_numbered_sections_code_relies_on():
    """The top-level sections 1-10 and the subsections cited today all have a heading."""
    need = {str(n) for n in range(1, 11)} | {"4.1", "4.2", "4.3", "4.4", "6.1", "6.2", "6.3", "9.1", "9.2"}
    assert need <= _sections()


def test_model_doc_section_numbers_are_unique():
    numbers = HEADING.findall(MODEL.read_text(encoding="utf-8"))
    assert len(numbers) == len(set(numbers))


def test_every_docs_citation_points_at_a_section_heading():
    """Each "docs/model.md §n.m" in src/, tests/ and the READMEs names a heading of docs/model.md."""
    known = _sections()
    dangling = [f"{f}:{line}: §{num}" for f, line, num in _citations() if num not in known]
    assert not dangling, "citations without a section in docs/model.md:\n" + "\n".join(dangling)


def test_no_citation_of_the_old_spec_is_left():
    """Every citation names docs/model.md: none of the retired "SPEC n" form is left."""
    old = re.compile(r"\bSPEC \d")
    left = [f"{path.relative_to(ROOT)}:{i}" for path in CITING if path.is_file()
            for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if old.search(line)]
    assert not left, left


def _read_cff() -> dict:
    """CITATION.cff as a mapping: with PyYAML when it is installed, else its top-level keys only."""
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    try:
        import yaml
    except ImportError:
        return {m.group(1): m.group(2).strip().strip('"') or True
                for m in re.finditer(r"^([a-z][a-z-]*):(.*)$", text, re.MULTILINE)}
    return yaml.safe_load(text)


def test_citation_cff_has_the_required_keys_and_cites_mav_and_the_paper():
    cff = _read_cff()
    for key in ("cff-version", "message", "title", "authors"):  # required by CFF 1.2.0
        assert cff.get(key), key
    assert str(cff["cff-version"]) == "1.2.0"
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    from mav.shared.version import __version__

    assert str(cff["version"]) == __version__ and pyproject["dynamic"] == ["version"]
    assert cff["license"] == pyproject["license"]["text"]
    if isinstance(cff.get("references"), list):  # parsed with PyYAML
        (paper,) = cff["references"]
        assert paper["type"] and paper["title"].startswith("An Evolutionary Robotics 3D model")
        assert [a["family-names"] for a in paper["authors"]] == ["Ruini", "Cangelosi"]
        assert all(a.get("name") or a.get("family-names") for a in cff["authors"])
    else:
        assert cff.get("references")


def test_license_matches_pyproject():
    license_text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert pyproject["license"] == {"text": "MIT"}
    assert license_text.startswith("MIT License\n")
    assert "Copyright (c) 2026 the mav developers" in license_text
    assert "THE SOFTWARE IS PROVIDED \"AS IS\", WITHOUT WARRANTY OF ANY KIND" in license_text
