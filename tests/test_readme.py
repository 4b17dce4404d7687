"""The README is a newcomer's guide that stays true, and the user documentation has no internal references.

* README.md: at most 250 lines; its table of the built-in scenarios names every built-in with its
  vehicles, simulated time and typical wall time as ``auvsync scenarios`` gives them; its first-scenario
  walk-through edits lines that exist in ``line.toml`` into a scenario that loads and converges; the
  error it shows is the one a typo gets; its figure is checked in.
* README.md and docs/**: every relative link names a file that exists, and every ``#anchor`` a heading
  of that page.
* README.md, docs/** and the built-in scenarios: no reference a user cannot follow (an issue number,
  the project's internal notes).
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

from auvsync_orchestrator.scenario import ScenarioError, builtin_names, builtin_text, builtin_wall_times, load_scenario

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
BUILTIN = ROOT / "orchestrator" / "scenario" / "builtin"
MAX_LINES = 250


def section(text: str, heading: str) -> str:
    """The body of the ``## heading`` section of a Markdown text (up to the next ``## ``)."""
    parts = re.split(r"^## +(.+?)\s*$", text, flags=re.M)
    bodies = {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}
    assert heading in bodies, f"README.md has no section '## {heading}' (sections: {list(bodies)})"
    return bodies[heading]


def fenced(text: str, language: str) -> list[str]:
    """The contents of the fenced code blocks of ``language`` in ``text``, in order."""
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.M | re.S)


def test_readme_is_at_most_250_lines():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines, more than {MAX_LINES}: move the detail to a page of docs/"


def scenario_table() -> dict:
    """{name: (vehicles, simulated time [s], wall time [s])} from the README's table of the built-ins."""
    rows = {}
    for line in section(README.read_text(encoding="utf-8"), "The built-in scenarios").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and re.fullmatch(r"`\w+`", cells[0]):
            name = cells[0].strip("`")
            assert name not in rows, f"README: {name} twice in the table of the built-in scenarios"
            rows[name] = (int(cells[2]), float(cells[3]), float(cells[4]))
    return rows


def test_readme_table_names_every_builtin_with_its_numbers():
    rows = scenario_table()
    assert sorted(rows) == builtin_names(), "README: the table of the built-in scenarios is not the list of `auvsync scenarios`"
    walls = builtin_wall_times()
    for name, (vehicles, sim, wall) in rows.items():
        scenario = load_scenario(name)
        assert vehicles == len(scenario.vehicles), f"README: {name} has {len(scenario.vehicles)} vehicles, not {vehicles}"
        assert sim == scenario.experiment.stop_time, f"README: {name} simulates {scenario.experiment.stop_time:g} s, not {sim:g}"
        assert name in walls and wall == round(walls[name], 1), \
            f"README: {name}'s typical wall time is {walls.get(name)} s in `auvsync scenarios`, not {wall:g}"


def test_readme_tells_how_to_start_and_call_the_cli():
    text = README.read_text(encoding="utf-8")
    quick = fenced(section(text, "Quick start"), "sh")[0]
    assert [line.split()[:2] for line in quick.splitlines()] == [["make", "demo"], ["make", "test"]]
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^demo:", makefile, flags=re.M) and re.search(r"^test:", makefile, flags=re.M)
    calling = section(text, "Calling `auvsync`")
    assert "source .venv/bin/activate" in calling and ".venv/bin/auvsync" in calling
    first = section(text, "A first run")
    assert "auvsync run circle --plot" in first
    mine = section(text, "Your first scenario")
    for command in ("auvsync scenarios --show line > my.toml", "auvsync check my.toml", "auvsync run my.toml"):
        assert command in mine, f"README, 'Your first scenario': no `{command}`"


def test_readme_first_scenario_edits_line_into_a_scenario_that_converges(tmp_path):
    """The lines the walk-through changes are lines of line.toml; with them the scenario loads, holds them and converges."""
    from auvsync_orchestrator.run import RunSettings, run_scenario

    mine = section(README.read_text(encoding="utf-8"), "Your first scenario")
    edits = fenced(mine, "toml")[0].splitlines()
    lines = builtin_text("line").splitlines()
    tables = []  # the table each line of line.toml is in ("" for the top level)
    for line in lines:
        tables.append(line.split("#")[0].strip() if line.startswith("[") else (tables[-1] if tables else ""))
    table = ""
    for edit in edits:
        if not edit.strip():
            continue
        if edit.startswith("["):  # the table the next edits are in, as line.toml writes it
            table = edit.split("#")[0].strip()
            assert table in tables, f"README: {table} is not a table of line.toml"
            continue
        key = edit.split("=")[0].strip()
        at = [i for i, line in enumerate(lines) if line.split("=")[0].strip() == key and tables[i] == table]
        assert len(at) == 1, f"README: `{key} = ...` is {len(at)} lines of line.toml's {table or 'top level'}, not one to change"
        lines[at[0]] = edit
    path = tmp_path / "my.toml"
    path.write_text("\n".join(lines) + "\n")
    sc = load_scenario(str(path))
    assert sc.experiment.stop_time == 60.0 and sc.vehicles[0].u_d == 2.0
    assert sc.vehicles[0].path.chi == pytest.approx(0.5236)
    _, summary = run_scenario(sc, RunSettings(engine="reference"), tmp_path / "out", tmp_path)
    assert summary["status"] == "completed"
    assert summary["final"]["cross_track_abs_max"] < 1e-3
    assert summary["final"]["u"][0] == pytest.approx(2.0, abs=1e-3)


def test_readme_shows_the_error_a_typo_gets(tmp_path):
    text = builtin_text("line")
    assert re.search(r"^k2 = ", text, flags=re.M)
    typo = tmp_path / "typo.toml"
    typo.write_text(re.sub(r"^k2 = ", "kk2 = ", text, flags=re.M))
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(typo))
    assert str(err.value) == "gains.kk2: unknown field (did you mean 'k2'?)"
    shown = section(README.read_text(encoding="utf-8"), "Your first scenario")
    assert f"auvsync: error: {err.value}" in shown
    typo.write_text(re.sub(r"^u_d = [0-9.]+", 'u_d = "fast"', typo.read_text(), flags=re.M))  # two mistakes: both, in order
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(typo))
    assert len(err.value.lines) == 2 and "\n".join(f"auvsync: error: {line}" for line in err.value.lines) in shown


def test_readme_figure_is_checked_in_with_its_command():
    text = README.read_text(encoding="utf-8")
    figure = re.search(r"!\[[^\]]*\]\((docs/img/[\w.-]+\.png)\)", text)
    assert figure, "README has no figure from docs/img/"
    path = ROOT / figure.group(1)
    assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{figure.group(1)}: not a PNG in the repository"
    assert "`auvsync run case1 --out out/demo --plot`" in text


def test_every_figure_of_the_docs_is_shown_with_the_command_that_made_it():
    """Each PNG of docs/img/ is shown by a page, and the caption within a few lines names the commands that made it."""
    shown = {}
    for page in pages():
        lines = page.read_text(encoding="utf-8").splitlines()
        for i, line in enumerate(lines):
            for m in re.finditer(r"!\[[^\]]*\]\(([^)]*img/([\w.-]+\.png))\)", line):
                caption = " ".join(lines[i:i + 8])
                # a figure of --plot or a frame of --animate names its run; the report's replay names the run and the report
                assert re.search(r"`auvsync run \w+ [^`]*--(plot|animate)`", caption) or (
                    re.search(r"`auvsync run \w+ [^`]*`", caption) and re.search(r"`auvsync report [^`]+`", caption)), \
                    f"{page.relative_to(ROOT)}:{i + 1}: {m.group(1)} has no `auvsync run ... --plot|--animate` (or run + report) that made it"
                shown[m.group(2)] = page
    images = {p.name for p in (DOCS / "img").glob("*.png")}
    assert images and images <= set(shown), f"docs/img: {sorted(images - set(shown))} shown by no page"


# -- links -------------------------------------------------------------------------------------------

def pages() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def slug(heading: str) -> str:
    """The anchor Python-Markdown's toc (MkDocs) gives a heading: its text lower-cased, punctuation dropped, spaces to '-'."""
    text = re.sub(r"`([^`]*)`", r"\1", heading)
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def anchors(path: Path) -> set:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.M | re.S)
    return {slug(m.group(1)) for m in re.finditer(r"^#{1,6} +(.+?)\s*$", text, flags=re.M)}


def links(path: Path):
    """(line number, target) of every Markdown link and image of ``path`` outside code blocks and spans."""
    text = path.read_text(encoding="utf-8")
    in_code = False
    for number, line in enumerate(text.splitlines(), start=1):
        if line.lstrip().startswith("```"):
            in_code = not in_code
            continue
        if in_code:
            continue
        for m in re.finditer(r"!?\[[^\]]*\]\(([^)\s]+)\)", re.sub(r"`[^`]*`", "", line)):
            yield number, m.group(1)


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    broken = []
    for number, target in links(page):
        if re.match(r"[a-z]+:", target):
            continue                                    # https:, mailto: ...
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        where = f"{page.relative_to(ROOT)}:{number}: {target}"
        if not dest.exists():
            broken.append(f"{where}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{where}: no heading with the anchor #{anchor} in {dest.relative_to(ROOT)}")
    assert not broken, "\n".join(broken)


def test_slug_is_that_of_mkdocs():
    assert slug("Exit codes and `status`") == "exit-codes-and-status"
    assert slug("summary.json") == "summaryjson"
    assert slug("Below pythonfmu: the loader shim's fast path") == "below-pythonfmu-the-loader-shims-fast-path"
    assert slug("Hung FMUs: `--fmu-timeout S`") == "hung-fmus-fmu-timeout-s"


# -- internal references -----------------------------------------------------------------------------

#: what a user cannot follow: the project's issue numbers and its internal notes
INTERNAL = [
    (re.compile(r"\bissues?\s*#?\d+", re.I), "an issue number"),
    (re.compile(r"(?:\(|\bPR\s*|\bpull request\s*)#\d+\b", re.I), "a pull-request number"),
    (re.compile(r"\bthe issue's\b", re.I), "a reference to an issue"),
    (re.compile(r"\bshared/"), "the internal notes folder"),
    (re.compile(r"\bshared notes\b", re.I), "the internal notes"),
    (re.compile(r"SCIENCE\.md|FMI-NOTES|STYLE\.md|plan\.md|_notes/"), "an internal notes file"),
    (re.compile(r"\bthe probe\b", re.I), "a design probe"),
]


def user_files() -> list[Path]:
    docs = [p for p in sorted(DOCS.rglob("*")) if p.is_file() and p.suffix in {".md", ".toml", ".py", ".ipynb"}]
    return [README, *docs, *sorted(BUILTIN.glob("*.toml"))]


def internal_references(text: str) -> list:
    return [(number, what, m.group(0)) for number, line in enumerate(text.splitlines(), start=1)
            for pattern, what in INTERNAL for m in pattern.finditer(line)]


def test_no_internal_references_in_readme_docs_and_builtins():
    found = [f"{path.relative_to(ROOT)}:{number}: {what}: {match!r}"
             for path in user_files() for number, what, match in internal_references(path.read_text(encoding="utf-8"))]
    assert not found, "references a user cannot follow:\n" + "\n".join(found)


@pytest.mark.parametrize("text", [
    "the figures of issue 10", "see Issue #12", "fixed (#7)", "see PR #31", "(the issue's case: k3 = 5000)",
    "see shared notes on the science", "after /work/shared/FMI-NOTES.md", "as SCIENCE.md says",
    "found by the probe that designed the shim",
])
def test_internal_references_are_found(text):
    assert internal_references(text)


@pytest.mark.parametrize("text", [
    "Olfati-Saber & Murray, IEEE TAC 2004", "T. Prestero, MSc thesis, MIT/WHOI 2001", "Fig. 3 and eq. (21)",
    "Section 4.1 of the paper", "`#:schema ./scenario.schema.json`", "the vehicles share one sync FMU", "vehicle #2 leads", "if the issue persists, rebuild the FMUs",
])
def test_sources_and_plain_words_are_not_internal(text):
    assert not internal_references(text)
