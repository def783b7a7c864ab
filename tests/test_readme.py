"""The README's library example runs as written (a new user's first copy-paste)."""

from __future__ import annotations

import re
from pathlib import Path


def test_using_the_library_example_runs():
    text = (Path(__file__).parents[1] / "README.md").read_text()
    section = text.split("## Using the library", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, re.S)
    assert block is not None
    scope: dict[str, object] = {}
    exec(compile(block.group(1), "README.md", "exec"), scope)  # noqa: S102 - our own README
    batch = scope["batch"]
    assert len(batch) == 1000 and batch.is_optimal().all()  # type: ignore[attr-defined]
    assert scope["tick"].is_optimal()  # type: ignore[attr-defined]
