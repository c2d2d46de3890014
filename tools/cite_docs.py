"""Rewrite "SPEC n.m" citations as "docs/model.md §n.m", so that every citation points at the repository.

    python3 tools/cite_docs.py --dry-run    # print every change, write nothing
    python3 tools/cite_docs.py              # rewrite the files in place

Scope: the files under src/ and tests/ that git does not ignore, and README.md, studies/README.md and
saved_individuals/README.md. Forms handled: "SPEC 6.2", "SPEC 6", lists ("SPEC 2, 3, 5, 6",
"SPEC 2 and 6.3") and ranges ("SPEC 4.2-4.3"), which become "docs/model.md §6.2",
"docs/model.md §2, §3, §5, §6", "docs/model.md §2 and §6.3", "docs/model.md §4.2-§4.3": every
section number carries its own "§", so `grep -rn "§"` finds them and a test can check each one.

The tool refuses to write (exit status 1) when a cited section has no heading in docs/model.md,
and it lists the remaining mentions of the word "spec" that no rule rewrites, for a person to edit.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = "docs/model.md"
SCOPE_DIRS = ("src", "tests")
SCOPE_FILES = ("README.md", "studies/README.md", "saved_individuals/README.md")
SKIP = {"tests/test_docs.py", "tests/test_architecture.py"}  # they describe the citation forms

_NUM = r"\d+(?:\.\d+)?"
_SEP = r"(?:, | and | or |-)"
CITATION = re.compile(rf"\bSPEC ({_NUM}(?:{_SEP}{_NUM})*)\b")
"""A citation: "SPEC" and one or more section numbers joined by ", ", " and ", " or " or "-"."""
_PART = re.compile(rf"({_SEP})?({_NUM})")
HEADING = re.compile(r"^#{1,6} (\d+(?:\.\d+)*) ", re.MULTILINE)
LEFTOVER = re.compile(r"\b[Tt]he spec\b|\bSPEC\b")

# Whole phrases that a number-for-number rewrite would get wrong: (old, new).
PHRASES = (
    (
        "The model is specified in `SPEC.md` of the\nproject's shared folder; code and tests cite its sections (\"SPEC 6.2\").",
        "The model is documented in [`docs/model.md`](docs/model.md); code and tests cite its\n"
        "sections (\"docs/model.md §6.2\").",
    ),
)


def sections(doc_text: str) -> set[str]:
    """Section numbers that have a heading in the model document ("6.2" for "### 6.2 Evasive target")."""
    return set(HEADING.findall(doc_text))


def cited(citation_numbers: str) -> list[str]:
    """The section numbers of one citation's number part ("2, 3, 6.3" -> ["2", "3", "6.3"])."""
    return [num for _, num in _PART.findall(citation_numbers)]


def _replacement(match: re.Match[str]) -> str:
    parts = [f"{sep}§{num}" for sep, num in _PART.findall(match.group(1))]
    return f"{DOC} " + "".join(parts)


def rewrite(text: str) -> tuple[str, int]:
    """``text`` with every citation rewritten, and the number of citations rewritten."""
    for old, new in PHRASES:
        text = text.replace(old, new)
    return CITATION.subn(_replacement, text)


def scope_files(root: Path = ROOT) -> list[Path]:
    """The files the tool rewrites: the scope's files git does not ignore (all files without git)."""
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "--",
                              *SCOPE_DIRS, *SCOPE_FILES], cwd=root,
                             capture_output=True, text=True, check=True).stdout.split()
        paths = [root / p for p in out]
    except (OSError, subprocess.CalledProcessError):
        paths = [p for d in SCOPE_DIRS for p in sorted((root / d).rglob("*")) if p.is_file()]
        paths += [root / f for f in SCOPE_FILES if (root / f).is_file()]
    return [p for p in paths if p.suffix in {".py", ".md", ".toml", ".txt", ".cfg"}
            and p.relative_to(root).as_posix() not in SKIP and p.is_file()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dry-run", action="store_true", help="print the changes, write nothing")
    args = parser.parse_args(argv)

    known = sections((ROOT / DOC).read_text(encoding="utf-8"))
    total, refs, changed_files, missing = 0, 0, 0, set()
    plans: list[tuple[Path, str]] = []
    leftovers: list[str] = []
    for path in scope_files():
        text = path.read_text(encoding="utf-8")
        new, _ = rewrite(text)
        n = 0
        rel = path.relative_to(ROOT).as_posix()
        for m in CITATION.finditer(text):
            nums = cited(m.group(1))
            n += 1
            refs += len(nums)
            missing.update(s for s in nums if s not in known)
        if new != text:
            changed_files += 1
            total += n
            plans.append((path, new))
            old_lines, new_lines = text.splitlines(), new.splitlines()
            if len(old_lines) == len(new_lines):
                for i, (a, b) in enumerate(zip(old_lines, new_lines, strict=True), 1):
                    if a != b:
                        print(f"{rel}:{i}:\n  - {a.strip()}\n  + {b.strip()}")
            else:
                print(f"{rel}: phrase rewritten ({n} citations)")
        for i, line in enumerate(new.splitlines(), 1):
            if LEFTOVER.search(line):
                leftovers.append(f"{rel}:{i}: {line.strip()}")

    verb = "would rewrite" if args.dry_run else "rewrote"
    print(f"\n{verb} {total} citations ({refs} section references) in {changed_files} files")
    if leftovers:
        print(f"\n{len(leftovers)} other mentions of the spec, to edit by hand:")
        print("\n".join(f"  {s}" for s in leftovers))
    if missing:
        print(f"\nsections cited but missing from {DOC}: {', '.join(sorted(missing))}", file=sys.stderr)
        return 1
    if not args.dry_run:
        for path, new in plans:
            path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
