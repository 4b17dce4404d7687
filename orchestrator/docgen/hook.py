"""The MkDocs hook of the documentation site (``hooks:`` in mkdocs.yml).

* The generated reference: a page holds a marker, ``<!-- auvsync-reference: NAME -->``, where the
  reference generated from the code goes (:func:`generators`); an unknown
  NAME fails the build.  The getting-started page is filled the same way, with the README's
  walk-through (:mod:`auvsync_orchestrator.docgen.readme`).
* Contributor notes out of the user pages: the paragraphs of a package's docstring that say what it
  may import (``May import: ...``, for the house rules) are dropped from the API page mkdocstrings
  renders from those docstrings.
* Links to the sources: a page may link a file of the repository outside ``docs/``
  (``[`run.py`](../orchestrator/run.py)``, as on a code host); the site does not hold the
  sources, so such a link becomes the file's path in code (``orchestrator/run.py``).  Only a file
  that exists is taken: a link to a missing one stays, and fails the strict build as broken.

MkDocs loads this file by its path (not as a module of the package), so it imports absolutely.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.exceptions import PluginError

from auvsync_orchestrator.docgen.cli_reference import cli_markdown
from auvsync_orchestrator.docgen.fmu_variables import fmu_markdown
from auvsync_orchestrator.docgen.readme import readme_markdown
from auvsync_orchestrator.docgen.scenario_keys import scenario_markdown

_MARKER = re.compile(r"<!--\s*auvsync-reference:\s*([\w-]+)\s*-->")
_LINK = re.compile(r"\[([^\]\n]+)\]\(([^)\s#]+)(#[^)\s]*)?\)")
_NOTE = re.compile(r"<p>May import:.*?</p>\s*", re.DOTALL)
_FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)


def generators() -> dict:
    """{marker name: function returning the Markdown of that reference}."""
    return {"scenario-keys": scenario_markdown, "cli": cli_markdown, "fmu-variables": fmu_markdown, "readme-walkthrough": readme_markdown}


def source_link(text: str, target: str, page_dir: Path, docs: Path, root: Path) -> str | None:
    """What a link to a source file becomes (None: it is no link to an existing file of the repository outside docs/)."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("/"):
        return None
    path = (page_dir / target).resolve()
    if path.is_relative_to(docs) or not path.is_relative_to(root) or not path.exists():
        return None
    shown = path.relative_to(root).as_posix()
    if path.is_file() and path.name == "__init__.py":
        shown = path.parent.relative_to(root).as_posix() + "/"
    bare = text.strip("`")
    return f"`{shown}`" if text.startswith("`") and shown.endswith(bare) else f"{text} (`{shown}`)"


def _sources(markdown: str, page_dir: Path, docs: Path, root: Path) -> str:
    def swap(match):
        made = source_link(match.group(1), match.group(2), page_dir, docs, root)
        return match.group(0) if made is None else made

    out, last = [], 0
    for fence in _FENCE.finditer(markdown):
        out += [_LINK.sub(swap, markdown[last:fence.start()]), fence.group(0)]
        last = fence.end()
    out.append(_LINK.sub(swap, markdown[last:]))
    return "".join(out)


def on_page_markdown(markdown: str, page, config, files) -> str:
    made = generators()

    def fill(match):
        name = match.group(1)
        if name not in made:
            raise PluginError(f"{page.file.src_uri}: unknown reference {name!r} (known: {sorted(made)})")
        return made[name]()

    docs = Path(config["docs_dir"]).resolve()
    root = Path(config["config_file_path"]).resolve().parent
    page_dir = (docs / page.file.src_uri).parent
    return _sources(_MARKER.sub(fill, markdown), page_dir, docs, root)


def without_notes(html: str) -> str:
    """A page's HTML less the contributor notes of the docstrings on it (the paragraphs ``May import: ...``)."""
    return _NOTE.sub("", html)


def on_page_content(html: str, page, config, files) -> str:
    return without_notes(html)
