"""The documentation site in a real browser, opened from ``file://`` as a user opens ``site/index.html``.

Debian's headless Chromium (the ``browser`` fixture of tests/conftest.py) at 1280 px: every link of
the sidebar reaches a page of the site with content (no directory listing: the site is built with
``use_directory_urls: false``), in the order mkdocs.yml's nav gives; the reference tables never
break a name (a scenario key, an option, an FMU variable) inside it; the search box says that
search needs a server where it cannot work.
"""

from __future__ import annotations

import pytest

from auvsync_orchestrator.docgen.scenario_keys import key_paths
from tests.test_docs import nav_pages

WIDTH = 1280  # px: a laptop's browser window

_SIDEBAR = """return Array.from(document.querySelectorAll('nav.md-nav--primary a.md-nav__link[href]'))
    .map(a => [a.textContent.trim(), a.href]);"""

# every inline code element of the first column of the page's tables: its text and the number of
# line boxes it is drawn on (more than one: the browser broke it across lines)
_FIRST_COLUMN = """return Array.from(document.querySelectorAll('article table td:first-child code'))
    .map(c => [c.textContent, c.getClientRects().length]);"""


@pytest.fixture(scope="module")
def wide(browser):
    browser.set_window_size(WIDTH, 1000)
    return browser


def _sidebar(driver) -> list:
    """[(title, address)] of the sidebar's page links, in order, less the links to a heading of the page shown."""
    return [(title, href) for title, href in driver.execute_script(_SIDEBAR) if "#" not in href]


def test_every_sidebar_link_reaches_a_page_with_content_from_file(site, wide):
    index = site / "index.html"
    wide.get(index.as_uri())
    links = _sidebar(wide)
    titles = [title for title, _ in links]
    assert titles[:2] == ["Home", "Getting started"] and titles[-1] == "Architecture", titles
    assert titles.index("Scenarios and runs") < titles.index("Performance") < titles.index("Scenario file") < titles.index("Python API")
    assert not [href for _, href in links if "/campaign/" in href], titles  # no example output page (docs/campaign/)
    assert titles == [title for title, _page in nav_pages()]  # mkdocs.yml's nav, every page of it, in its order
    for title, href in links:
        assert href.startswith("file://") and href.endswith(".html"), (title, href)
        wide.get(href)
        assert wide.current_url == href
        assert wide.execute_script("return document.querySelector('nav.md-nav--primary') !== null"), f"{title}: {href} is no page of the site"
        heading = wide.execute_script("const h = document.querySelector('article h1'); return h ? h.textContent.trim() : '';")
        words = len(wide.execute_script("return document.querySelector('article').innerText;").split())
        assert heading and words > 100, (title, href, heading, words)
        assert _sidebar(wide) == links, f"{title}: another sidebar"  # the same navigation on every page


def test_a_page_opened_from_file_says_search_needs_a_server(site, wide):
    """The theme hides its search box from file:// (its web worker cannot start there): the header says why, in its place."""
    wide.get((site / "guides" / "scenarios.html").as_uri())
    search = wide.find_element("css selector", ".md-search")
    note = wide.find_element("css selector", ".md-header .auvsync-search-note")
    assert not search.is_displayed() and note.is_displayed()
    assert note.text == "Search needs a server: make docs-serve"


@pytest.mark.parametrize("page", ["scenario", "cli", "fmu-variables"])
def test_no_name_of_a_reference_table_is_broken_at_1280_px(site, wide, page):
    wide.get((site / "reference" / f"{page}.html").as_uri())
    assert wide.execute_script("return window.innerWidth;") >= WIDTH - 20  # (less a scroll bar)
    cells = wide.execute_script(_FIRST_COLUMN)
    assert len(cells) > 20
    broken = [text for text, lines in cells if lines != 1]
    assert broken == [], f"{page}: names drawn on more than one line: {broken[:10]}"
    if page == "scenario":
        assert sorted(text for text, _ in cells) == sorted(key_paths())  # the cells are the keys, whole
    # and the description column keeps room to be read: the table's last column is at least 200 px wide
    narrowest = wide.execute_script("""return Math.min(...Array.from(document.querySelectorAll('article table tr td:last-child'))
        .map(td => td.getBoundingClientRect().width));""")
    assert narrowest >= 200, f"{page}: a description column {narrowest:.0f} px wide"
