"""The install lock: constraints.txt pins every dependency pyproject.toml names (torch aside:
`make setup` picks its build for the machine), and the installed versions are the pinned ones."""

import re
from importlib import metadata
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib", reason="tomllib needs Python >= 3.11")

ROOT = Path(__file__).resolve().parents[1]


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[ ;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_every_dependency_is_pinned_and_installed_at_its_pin():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]  # make setup installs every extra
    wanted = {_name(r) for r in project["dependencies"] + sum(extras.values(), [])}
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pins[name.lower().replace("_", "-")] = version
    missing = sorted(wanted - {"torch"} - set(pins))
    assert not missing, f"run `make lock`: {missing} are not pinned in constraints.txt"
    assert not {n for n in pins if n == "torch" or n.startswith(("nvidia-", "triton"))}
    for name in sorted(wanted - {"torch"}):
        assert metadata.version(name) == pins[name], f"{name}: installed != pinned; make setup"
