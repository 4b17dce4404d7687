"""The documentation site: ``mkdocs build --strict`` passes, and its generated reference covers the code.

The site is built once (as ``make docs`` builds it, into a temporary folder); the reference pages
are then read back from its HTML and compared with the code, walked here on its own: every key of
the scenario's JSON Schema, every argument of every command of the CLI's parser, every variable
declared by the three FMUs.  A key, option or variable added without documentation, or a page
whose marker is no longer filled in, fails here.
"""

from __future__ import annotations

import argparse
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from pydantic import Field

from auvsync_orchestrator.cli import _parser
from auvsync_orchestrator.docgen.hook import source_link
from auvsync_orchestrator.scenario.models import json_schema
from auvsync_orchestrator.scenario.models.base import UNITLESS, Table

ROOT = Path(__file__).resolve().parents[1]


class _Tables(HTMLParser):
    """The tables of a page: [(id of the heading above it, [[cell text, ...], ...])]; and its resources."""

    def __init__(self):
        super().__init__()
        self.tables, self.heading, self.resources = [], None, []
        self._rows = self._cell = None
        self._in_heading = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag in ("h2", "h3", "h4"):
            self.heading = attrs.get("id")
        elif tag == "table":
            self._rows = []
        elif tag == "tr" and self._rows is not None:
            self._rows.append([])
        elif tag in ("td", "th") and self._rows is not None:
            self._cell = []
        if tag in ("script", "img", "iframe", "audio", "video", "source") and attrs.get("src"):
            self.resources.append(attrs["src"])
        if tag == "link" and attrs.get("href"):
            self.resources.append(attrs["href"])

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._rows[-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table" and self._rows is not None:
            self.tables.append((self.heading, [r for r in self._rows[1:] if r]))  # less the header row
            self._rows = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _read(path: Path) -> _Tables:
    parser = _Tables()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


# the site: tests/conftest.py's session fixture (built once, strict, as make docs builds it)


def _page(site: Path, name: str) -> _Tables:
    path = site / "reference" / f"{name}.html"
    assert path.exists(), f"no page {path}"
    return _read(path)


def test_the_site_builds_strict_with_the_reference_pages(site):
    for name in ("scenario", "cli", "fmu-variables", "api"):
        text = (site / "reference" / f"{name}.html").read_text(encoding="utf-8")
        assert "auvsync-reference:" not in text, f"{name}: a marker was not filled in"
    assert (site / "architecture.html").exists()


def test_nothing_is_fetched_from_the_web(site):
    """Every script, style, image and font a page loads is a file of the site: no CDN, no web fonts."""
    remote = {}
    for page in site.rglob("*.html"):
        found = [r for r in _read(page).resources if re.match(r"^(https?:)?//", r)]
        if found:
            remote[str(page.relative_to(site))] = found
    assert remote == {}
    css = "".join(p.read_text(encoding="utf-8") for p in site.rglob("*.css"))
    assert not re.search(r"@import\s+url\(\s*['\"]?(https?:)?//|fonts\.googleapis", css)


# --- the scenario keys -----------------------------------------------------------------------------

def _schema_keys(schema: dict) -> dict:
    """{TOML path: [its JSON Schema in each table variant]} of every key of a scenario file, through the schema's $refs and unions."""
    defs = schema["$defs"]
    out = {}

    def tables(prop):
        """The table schemas a key holds, and whether as an array of tables."""
        if "$ref" in prop:
            return [defs[prop["$ref"].split("/")[-1]]], False
        for union in ("anyOf", "oneOf"):
            if union in prop:
                found, many = [], False
                for option in prop[union]:
                    more, m = tables(option)
                    found += more
                    many = many or m
                return found, many
        if prop.get("type") == "array" and "$ref" in prop.get("items", {}):
            return tables(prop["items"])[0], True
        return [], False

    def walk(table, path):
        for name, prop in table.get("properties", {}).items():
            at = f"{path}.{name}" if path else name
            out.setdefault(at, []).append(prop)
            found, many = tables(prop)
            for sub in found:
                walk(sub, at + ("[*]" if many else ""))

    walk(schema, "")
    return out


def _undocumented(schema: dict) -> list:
    """Keys of a schema (and of its $defs) with no description, no unit, or a description that does not end with its unit."""
    bad = []
    for name, table in [("", schema), *schema.get("$defs", {}).items()]:
        for key, prop in table.get("properties", {}).items():
            unit, text = prop.get("unit"), prop.get("description") or ""
            if not text or not unit or (unit not in UNITLESS and not text.endswith(f" [{unit}]")):
                bad.append(f"{name}.{key}".lstrip("."))
    return bad


def test_every_key_has_a_description_and_a_unit():
    assert _undocumented(json_schema()) == []


def test_a_key_without_its_unit_is_found():
    class Undocumented(Table):
        x: float = Field(0.0, description="a length")
        y: float = Field(0.0, description="a length", json_schema_extra={"unit": "m"})
        z: float = Field(0.0, description="a length [m]", json_schema_extra={"unit": "m"})

    assert _undocumented(Undocumented.model_json_schema()) == ["x", "y"]


def test_the_reference_lists_every_scenario_key(site):
    keys = _schema_keys(json_schema())
    rows = [row for _heading, table in _page(site, "scenario").tables for row in table]
    listed = {row[0] for row in rows}
    assert {"network.bit_rate", "network.loss.p_gb", "vehicles[*].path.lane_spacing", "controller.current_compensation",
            "vehicle_model.limits.tau_F", "vehicles[*].model.limits.tau_F", "environment.current.sigma", "formation[*].offsets",
            "network.topology[*].edges", "vehicles[*].path.points"} <= set(keys)
    assert listed == set(keys)
    for row in rows:
        path, kind, unit, default, bounds, description = row
        assert kind and unit and default and bounds and description, row
        assert any(_row_says(row, prop) for prop in keys[path]), (row, keys[path])
    assert len(rows) == sum(map(len, keys.values()))  # one row per key of each table variant


def _row_says(row, prop) -> bool:
    """The row gives the key's unit and its numeric bounds as the schema does."""
    unit, bounds = row[2], row[4]
    if prop["unit"] not in UNITLESS and unit != prop["unit"]:
        return False
    options = [prop, *prop.get("anyOf", [])]
    for bound, text in (("exclusiveMinimum", "> "), ("minimum", ">= "), ("maximum", "<= ")):
        for option in options:
            value = option.get(bound)
            if value is not None and text + (f"{value:g}" if isinstance(value, float) else str(value)) not in bounds:
                return False
    return True


def test_the_reference_gives_defaults_and_bounds():
    from auvsync_orchestrator.docgen.scenario_keys import sections

    rows = {row[0]: row for s in sections() for row in s.rows}
    assert rows["network.bit_rate"][2:6] == ("number", "`bit/s`", "`80.0`", "> 0")
    assert rows["network.loss.p_gb"][3:6] == ("1 (dimensionless)", "`0.0`", ">= 0, <= 1")
    assert rows["vehicles[*].path.lane_spacing"][3:6] == ("`m`", "**required**", "> 0, <= 1e+07")
    assert rows["vehicles[*].path.lanes"][5] == ">= 1, <= 1000" and rows["experiment.stop_time"][5] == "> 0, <= 1e+07"
    assert rows["controller.current_compensation"][2] == 'one of `"none"`, `"feedforward"`, `"estimate"`'
    assert rows["vehicles[*].speed_band"][5] == "exactly 2 entries"


# --- the CLI ---------------------------------------------------------------------------------------

def _commands(parser, words=()):
    """{anchor of the command's section: [names of its arguments]} of the parser and every subcommand below it."""
    out = {"-".join(words) or "auvsync": [a.option_strings[0] if a.option_strings else (a.metavar or a.dest) for a in parser._actions
                                          if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out.update(_commands(sub, (*words, name)))
    return out


def test_the_reference_lists_every_command_and_option(site):
    page = _page(site, "cli")
    listed = {}
    for heading, table in page.tables:
        if table and table[0] and len(table[0]) == 4:  # argument | value | default | help
            listed[heading] = [row[0].split(",")[0].strip() for row in table]
            assert all(row[3] for row in table), table
    expected = _commands(_parser())
    assert {"run", "campaign-run", "scenarios", "build"} <= set(expected)
    assert "--stop-time" in expected["run"] and "--workers" in expected["campaign-run"]
    assert listed == {name: args for name, args in expected.items() if args}
    text = (site / "reference" / "cli.html").read_text(encoding="utf-8")
    assert "130, 143" in text and "exit codes" in text  # the epilogs
    assert str(ROOT) not in text  # defaults under the checkout are shown as &lt;repository&gt;/...


# --- the FMU variables -----------------------------------------------------------------------------

def _fmu_tables(site) -> dict:
    return {heading: table for heading, table in _page(site, "fmu-variables").tables}


@pytest.mark.parametrize(("section", "module"), [("vehicle", "auvsync_vehicle_fmu.slave"), ("controller", "auvsync_controller_fmu.slave")])
def test_the_reference_lists_every_variable(site, section, module):
    import importlib

    declared = importlib.import_module(module).VARIABLES
    rows = _fmu_tables(site)[section]
    assert [row[0] for row in rows] == [v.name for v in declared]
    for row, var in zip(rows, declared):
        name, causality, variability, kind, unit, start, bounds, description = row
        assert causality == var.causality and kind == var.kind and description == var.description, row
        assert unit == var.unit or (var.unit == "1" and unit == "1 (dimensionless)"), row
        assert variability == ("fixed" if var.causality == "parameter" else "discrete" if var.kind == "Integer" else "continuous"), row


def test_the_sync_variables_are_listed_as_patterns_of_n(site):
    from auvsync_sync_fmu.slave import variables

    rows = _fmu_tables(site)["synchronisation"]
    patterns = []
    for row in rows:
        match = re.fullmatch(r"(\w+)(?: \((\w) = 1\.\.(\d*)N\))?", row[0])
        assert match, row
        name, letter, times = match.groups()
        if letter is None:
            regex = re.escape(name)
        else:  # the index letter where it stands between underscores (link_k_i: k is the entry, i a literal suffix)
            regex = re.sub(rf"(?<=_){letter}(?=_|$)", r"(\\d+)", name, count=1)
        patterns.append((re.compile(regex), int(times or 1) if letter else None, row))
    for n in (2, 3, 5):
        declared = variables(n)
        matched = {id(p): [] for p in patterns}
        for var in declared:
            hits = [p for p in patterns if p[0].fullmatch(var.name)]
            assert len(hits) == 1, (n, var.name, [h[2][0] for h in hits])
            matched[id(hits[0])].append(var)
        for pattern in patterns:
            members = matched[id(pattern)]
            expected = 1 if pattern[1] is None else pattern[1] * n
            assert len(members) == expected, (n, pattern[2][0], len(members))
            assert all(m.causality == pattern[2][1] and m.kind == pattern[2][3] for m in members), pattern[2]
    assert all(row[4] and row[7] for row in rows)


# --- the links to the sources, the API page --------------------------------------------------------

def test_a_link_to_a_source_file_becomes_its_path(tmp_path):
    docs = ROOT / "docs"
    assert source_link("`run.py`", "../orchestrator/run.py", docs, docs, ROOT) == "`orchestrator/run.py`"
    assert source_link("`parallel/`", "../orchestrator/cosim/parallel/__init__.py", docs, docs, ROOT) == "`orchestrator/cosim/parallel/`"
    assert source_link("the house rules", "../tests/house.py", docs, docs, ROOT) == "the house rules (`tests/house.py`)"
    assert source_link("`gone.py`", "../orchestrator/gone.py", docs, docs, ROOT) is None  # stays a link: strict mode fails on it
    assert source_link("a page", "reference/cli.md", docs, docs, ROOT) is None
    assert source_link("a site", "https://example.org/x.py", docs, docs, ROOT) is None


def test_the_api_page_documents_the_module(site):
    text = (site / "reference" / "api.html").read_text(encoding="utf-8")
    assert text.count('class="doc doc-object doc-function"') >= 3, "mkdocstrings documented no functions"
    for name in ("auvsync.run", "auvsync.load", "auvsync.load_scenario", "auvsync.campaign", "auvsync.Run", "auvsync.Scenario"):
        assert f'id="{name}"' in text, f"the API page does not document {name}"
    assert "May import:" not in text and "make house" not in text  # the packages' contributor notes stay off the user page


def test_the_api_page_loses_only_the_notes():
    from auvsync_orchestrator.docgen.hook import without_notes

    html = "<p>Runs a scenario.</p>\n<p>May import: `auvsync_orchestrator.api`\n(floor 7, <code>make house</code>).</p>\n<p>Errors.</p>"
    assert without_notes(html) == "<p>Runs a scenario.</p>\n<p>Errors.</p>"


# --- the getting-started page, the navigation -------------------------------------------------------

def test_the_walkthrough_takes_the_readme_sections_with_the_sites_links():
    from auvsync_orchestrator.docgen.readme import ReadmeError, walkthrough

    text = ("# t\n\nintro ![f](docs/img/a.png)\n\n## One\n\nsee [g](docs/guides/x.md#y), [c](orchestrator/run.py), [w](https://e.org/a.md)"
            " and [h](#two)\n\n## Two\n\n![f](docs/img/a.png)\n\n## Where to go next\n\n[z](docs/z.md)\n\n## Licence\n")
    made = walkthrough(text)
    assert made == ("## One\n\nsee [g](guides/x.md#y), [c](../orchestrator/run.py), [w](https://e.org/a.md) and [h](#two)\n\n"
                    "## Two\n\n![f](img/a.png)\n")
    with pytest.raises(ReadmeError, match="no section '## Where to go next'"):
        walkthrough("## One\n\ntext\n")


def _headings(path: Path, tag: str) -> list:
    found = re.findall(rf"<{tag} id=\"[^\"]*\">(.*?)<a class=\"headerlink\"", path.read_text(encoding="utf-8"), flags=re.S)
    return [re.sub(r"<[^>]+>", "", h).strip() for h in found]


def test_getting_started_is_the_readmes_walkthrough(site):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    sections = re.findall(r"^## +(.+?)\s*$", readme, flags=re.M)
    expected = [s.replace("`", "") for s in sections[:sections.index("Where to go next")]]
    assert len(expected) >= 6 and expected[0] == "Quick start"
    page = site / "getting-started.html"
    assert _headings(page, "h2") == expected
    text = page.read_text(encoding="utf-8")
    words = " ".join(re.sub(r"<[^>]+>", "", text).split())
    assert "auvsync check my.toml" in words and "auvsync scenarios --show line &gt; my.toml" in words and "auvsync-reference" not in text
    assert 'href="guides/scenarios.html"' in text and 'href="reference/scenario.html"' in text  # the README's links, the site's
    assert "docs/guides" not in text


def nav_pages() -> list:
    """[(title, page)] of mkdocs.yml's nav, in order (the sections flattened)."""
    import yaml

    def pages(entries):
        for entry in entries:
            (title, value), = entry.items()
            yield from (pages(value) if isinstance(value, list) else [(title, value)])

    return list(pages(yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))["nav"]))


def test_the_navigation_is_set_in_reading_order(site):
    """mkdocs.yml's nav: every page of docs/ but the example output pages, the guides in the home page's order."""
    import yaml

    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))["nav"]
    assert [next(iter(entry)) for entry in nav] == ["Home", "Getting started", "Guides", "Reference", "For contributors"]
    listed = [page for _title, page in nav_pages()]
    on_disk = sorted(p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md"))
    assert sorted(listed) == sorted(p for p in on_disk if not p.startswith("campaign/"))
    guides = [p for p in listed if p.startswith("guides/")]
    home = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    assert guides == re.findall(r"^\| \[[^\]]+\]\((guides/[\w-]+\.md)\)", home, flags=re.M)  # the home page's table, in its order
    assert listed.index("reference/scenario.md") > listed.index("guides/performance.md") > listed.index("getting-started.md")
    assert (site / "campaign" / "case1_k1_u0_summary.html").exists()  # built (a guide links it), not in the navigation
