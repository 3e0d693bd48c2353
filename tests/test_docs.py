"""The README and docs/ pages: every link inside the repository leads to a file that exists,
and every documented command composes."""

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


# A command in a fenced block: `vitacman-<entry> ...` or `.venv/bin/vitacman-<entry> ...` at a
# line's start (`&&` chains and `\` continuations included; `$ ` lines are transcripts of a
# shown session, not commands to copy).
COMMAND = re.compile(
    r"^(?:\.venv/bin/)?vitacman-(assets|build|train|eval|infer|demo)(?:\s+(.*))?$")
FENCE = re.compile(r"^```(?:bash|sh)?\n(.*?)^```", re.M | re.S)


def documented_commands(text: str) -> list[tuple[str, list[str]]]:
    """(entry point, override list) of every command in the page's bash blocks. A `...` stands
    for the rest of the command shown above it and is dropped, as are `[optional]` tokens and
    `--cfg job`; a `<placeholder>` becomes a path; a sweep (`-m seed=0,1,2`) takes its first
    value."""
    import shlex

    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser, found = OverridesParser.create(), []
    for block in FENCE.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            for part in line.split("&&"):
                match = COMMAND.match(part.strip())
                if not match:
                    continue
                tokens = shlex.split(re.sub(r"<[^>]*>", "/placeholder", match[2] or ""),
                                     comments=True)
                tokens = [t for t in tokens if t not in ("...", "-m", "--cfg", "job")
                          and not (t.startswith("[") and t.endswith("]"))]
                overrides = []
                for token, o in zip(tokens, parser.parse_overrides(tokens), strict=True):
                    if o.is_sweep_override():
                        token = f"{o.get_key_element()}={next(o.sweep_string_iterator())}"
                    overrides.append(token)
                found.append((match[1], overrides))
    return found


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT_DIR)))
def test_documented_commands_compose_as_written(page):
    """Every documented command's overrides compose with its entry point's config: a renamed
    key, a group option that is gone or a sweep that does not parse fails here. (Composed, not
    run: the paper-scale ones need GPUs and data; tests/test_experiments.py runs every
    experiment shrunk.)"""
    from vitacman.config import compose

    for entry, overrides in documented_commands(page.read_text()):
        try:
            compose(entry, overrides)
        except Exception as err:  # noqa: BLE001 - reported with the command
            pytest.fail(f"{page.name}: vitacman-{entry} {' '.join(overrides)}\n  {err}")


def test_documented_commands_are_found():
    text = ("```bash\n.venv/bin/vitacman-eval -m seed=0,1,2 eval.x=<run>/a.ckpt ...  # note\n"
            "vitacman-assets && vitacman-build \\\n  dataset=small\n"
            "$ vitacman-eval shown=1\n```\n")
    assert documented_commands(text) == [("eval", ["seed=0", "eval.x=/placeholder/a.ckpt"]),
                                         ("assets", []), ("build", ["dataset=small"])]
