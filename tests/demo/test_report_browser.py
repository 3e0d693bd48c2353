"""The tiny demo's report.html, opened in headless Chromium (Debian's package, installed by
`make setup` through scripts/setup_chromium.sh; driven by Playwright): what a reader sees."""

import os
import re
import shutil

import pytest

CHROMIUM = os.environ.get("VITACMAN_CHROMIUM") or shutil.which("chromium")
# as root Chromium needs --no-sandbox; the rest keeps it off this machine's closed network
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium: run scripts/setup_chromium.sh (as root on Debian)")]

# per rendered table: each column's computed alignment, taken from the first body row
ALIGNMENTS = """() => [...document.querySelectorAll('table')].map(t => {
    const row = t.querySelectorAll('tr')[1];
    return row ? [...row.children].map(c => getComputedStyle(c).textAlign) : [];
})"""
# visible text outside code spans and blocks
PROSE = """() => { const b = document.body.cloneNode(true);
    b.querySelectorAll('code, pre').forEach(e => e.remove()); return b.textContent; }"""


def _markdown_alignments(markdown: str) -> list[list[str]]:
    """Each pipe table's column alignments as its `|---|---:|:-:|` row declares them."""
    found = []
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and all(c and set(c) <= set("-:") for c in cells):
            found.append(["center" if c.startswith(":") and c.endswith(":")
                          else "right" if c.endswith(":") else "left" for c in cells])
    return found


def test_report_reads_in_a_browser(tiny_demo):
    from playwright.sync_api import sync_playwright

    _, demo = tiny_demo
    markdown = demo.report_md.read_text()
    errors = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on("pageerror", lambda err: errors.append(str(err)))
        page.goto(demo.report_html.resolve().as_uri())
        prose = page.evaluate(PROSE)
        weights = page.evaluate("() => [...document.querySelectorAll('strong')]"
                                ".map(e => Number(getComputedStyle(e).fontWeight))")
        alignments = page.evaluate(ALIGNMENTS)
        widths = page.evaluate("() => [document.scrollingElement.scrollWidth, innerWidth]")
        images = page.evaluate("() => [...document.images].map(i => i.complete && i.naturalWidth)")
        browser.close()
    assert not errors
    assert "**" not in prose  # bold cells of table.md are bold, not asterisks
    assert weights and min(weights) >= 600, weights
    # every table aligns its columns as report.md declares (numbers right, commands left)
    assert alignments == _markdown_alignments(markdown)
    assert widths[0] <= widths[1], f"the page is {widths[0]} px wide in a {widths[1]} px window"
    assert len(images) == len(re.findall(r"^!\[", markdown, re.M)) and all(images), images
