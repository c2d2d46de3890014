"""User strings in the report's Markdown: one escape for every name and value ``mav report`` writes.

Grid values, params keys, run and study names, claim ids and statements come from files a user (or
someone else) wrote; a Markdown renderer that passes raw HTML through (Jupyter, pandoc, several
static-site tools) would show an element from a file name. :func:`md_text` writes ``&``, ``<`` and
``>`` as entities, escapes the punctuation that starts code, emphasis, links or table cells, and
puts line breaks on one line; :func:`md_link` percent-encodes a link's target.
"""

from __future__ import annotations

from urllib.parse import quote

_PUNCTUATION = {c: "\\" + c for c in "\\`*[]|~"}
_ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;", "\n": " ", "\r": " "}


def md_text(value: object) -> str:
    """``value`` as literal Markdown text (inline, a heading or a table cell): no HTML, no markup."""
    return "".join(_ENTITIES.get(c) or _PUNCTUATION.get(c) or c for c in str(value))


def md_link(path: str) -> str:
    """A relative link target (a figure's file name), percent-encoded except its ``/``."""
    return quote(path, safe="/")
