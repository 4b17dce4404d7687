"""The getting-started page of the site: the README's walk-through, taken from README.md when the site is built.

The README is a newcomer's first page on a code host, the site's "Getting started" the same text:
one source, so the two cannot drift.  The page takes every ``## `` section of the README from its
first one up to the one that points elsewhere (``Where to go next``: on the site the navigation
does that), and rewrites the README's links, which are relative to the repository's root, to the
site's: ``docs/guides/scenarios.md`` becomes ``guides/scenarios.md``; a link to a file outside
``docs/`` becomes ``../path``, which the hook then turns into the file's path (the site does not
hold the sources).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
#: the first README section the site leaves out, and every one after it
STOP_AT = "Where to go next"

_SECTION = re.compile(r"^## +(.+?)\s*$", re.M)
_LINK = re.compile(r"(!?\[[^\]\n]*\]\()([^)\s]+)(\))")


class ReadmeError(ValueError):
    """The README lacks what the page takes from it."""


def _site_target(target: str) -> str:
    """A README link's target, as seen from a page at the top of docs/."""
    if re.match(r"^([a-z][a-z0-9+.-]*:|#|/)", target):
        return target
    return target[len("docs/"):] if target.startswith("docs/") else "../" + target


def walkthrough(text: str) -> str:
    """The Markdown of the README's sections before ``STOP_AT``, with the links the site's."""
    starts = [m for m in _SECTION.finditer(text)]
    if not starts:
        raise ReadmeError("README.md: no '## ' section to take")
    names = [m.group(1) for m in starts]
    if STOP_AT not in names:
        raise ReadmeError(f"README.md: no section '## {STOP_AT}' (sections: {names})")
    end = starts[names.index(STOP_AT)].start()
    body = text[starts[0].start():end]
    return _LINK.sub(lambda m: m.group(1) + _site_target(m.group(2)) + m.group(3), body).rstrip() + "\n"


def readme_markdown() -> str:
    """The walk-through of the README of this checkout."""
    return walkthrough(README.read_text(encoding="utf-8"))
