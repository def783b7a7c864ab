"""The documentation: the site builds without a warning, and the guides' code runs as written."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from graspopt.cli import main
from graspopt.robot import salisbury_urdf_path

ROOT = Path(__file__).parents[1]


def blocks(page: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", (ROOT / "docs" / page).read_text(), flags=re.S)


@pytest.mark.long
def test_docs_build_strict(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "index.html").exists()


def test_own_hand_guide_scene_and_code_run(tmp_path, capsys, monkeypatch):
    (tmp_path / "my_hand.urdf").write_text(salisbury_urdf_path().read_text())
    (scene,) = blocks("own_hand.md", "toml")
    (tmp_path / "my_scene.toml").write_text(scene)
    assert main(["plan", str(tmp_path / "my_scene.toml")]) == 0
    assert "verdict: HELD" in capsys.readouterr().out
    python = [b for b in blocks("own_hand.md", "python") if "from_urdf" in b]
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(python[0], namespace)  # noqa: S102 - the guide's own code, as a user would paste it
    assert namespace["plan"].is_held(namespace["hand"].torque_limits)


def test_index_snippet_runs():
    (code,) = blocks("index.md", "python")
    namespace: dict = {}
    exec(code.replace("print(plan.table())", ""), namespace)  # noqa: S102
    assert namespace["plan"].is_held()


def test_license_and_changelog_exist():
    assert "BSD 3-Clause" in (ROOT / "LICENSE").read_text() or "Redistribution and use" in (
        ROOT / "LICENSE").read_text()
    assert os.path.getsize(ROOT / "CHANGELOG.md") > 0


@pytest.mark.long
def test_dataset_guide_code_runs(tmp_path, monkeypatch):
    pytest.importorskip("dask.distributed")
    (code,) = blocks("dataset.md", "python")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(code, namespace)  # noqa: S102 - the guide's own code, as a user would paste it
    assert namespace["table"].num_rows == 1000 and namespace["best"].num_rows == 10
    objectives = namespace["best"].column("objective").to_numpy()
    assert (objectives[:-1] <= objectives[1:]).all()
