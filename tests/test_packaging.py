"""The declared dependency bounds are the tested ones: pyproject's lower bounds are the versions that
.ci/constraints-lowest.txt pins (CI runs the quick suite once more on exactly those)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _name(requirement: str) -> str:
    return re.split(r"[\[<>=!~; ]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_every_lower_bound_is_the_pinned_lowest_version():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = list(project["dependencies"])
    for extra in ("test", "sim", "proxqp", "docs", "rank"):
        declared += project["optional-dependencies"][extra]
    lowest = {}
    for line in (ROOT / ".ci" / "constraints-lowest.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            lowest[_name(name)] = version.strip()
    tools = {"ruff", "mypy"}  # lint and types: CI runs them on the latest versions only
    bounds = {}
    for requirement in declared:
        match = re.search(r">=([0-9][0-9.]*)", requirement)
        assert match, f"pyproject: {requirement!r} declares no lower bound"
        bounds[_name(requirement)] = match.group(1)
    untested = {n: v for n, v in bounds.items() if n not in tools and lowest.get(n) != v}
    assert not untested, f"lower bounds not pinned in .ci/constraints-lowest.txt: {untested}"
    assert set(lowest) <= set(bounds), f"pinned but not declared: {set(lowest) - set(bounds)}"
