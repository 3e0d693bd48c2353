"""The README and docs/ pages: every link inside the repository leads to a file that exists."""

import re

import pytest

from vitacman.config import ROOT_DIR

PAGES = [ROOT_DIR / "README.md", *sorted((ROOT_DIR / "docs").rglob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT_DIR)))
def test_links_inside_the_repository_resolve(page):
    broken = []
    for target in LINK.findall(page.read_text()):
        if target.startswith(("http://", "https://", "#", "mailto:")):
            continue
        path = (page.parent / target.split("#")[0]).resolve()
        if not path.is_relative_to(ROOT_DIR.resolve()):
            continue  # ../shared/...: beside the checkout, not in it
        if not path.exists():
            broken.append(target)
    assert not broken, f"{page.name}: broken links {broken}"


def test_every_docs_page_is_linked_from_the_readme():
    readme = (ROOT_DIR / "README.md").read_text()
    for page in PAGES[1:]:
        if page.parent.name == "results":
            continue  # linked from their stage's page
        assert f"docs/{page.relative_to(ROOT_DIR / 'docs')}" in readme, page.name
