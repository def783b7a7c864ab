"""`import graspopt` stays light: heavy dependencies load only when a name that needs them is used."""

from __future__ import annotations

import json
import subprocess
import sys

import graspopt

#: Never imported by `import graspopt` or `graspopt --help` (numba: the compiled solver is lazy too).
HEAVY = ("cvxpy", "scipy.signal", "matplotlib", "pinocchio", "numba", "clarabel", "osqp", "example_robot_data")


def loaded_after(code: str) -> list[str]:
    probe = f"import sys, json\n{code}\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_import_does_not_load_heavy_modules():
    for code in ("import graspopt", "import graspopt.cli",
                 "from graspopt.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"):
        mods = set(loaded_after(code))
        heavy = [m for m in HEAVY if m in mods or any(x.startswith(m + ".") for x in mods)]
        assert heavy == [], (code, heavy)


def test_every_public_name_resolves_and_all_is_the_table():
    assert graspopt.__all__ == sorted([*graspopt._EXPORTS, *graspopt._SUBMODULES])
    for name, module in graspopt._EXPORTS.items():
        assert getattr(graspopt, name).__module__ == module, name  # defined there, not re-exported
    for name in graspopt._SUBMODULES:
        assert getattr(graspopt, name).__name__ == f"graspopt.{name}"
    assert set(graspopt.__all__) <= set(dir(graspopt))
    # the closed loop's entry point is at the top level
    from graspopt.control import GraspController

    assert graspopt.GraspController is GraspController


def test_unknown_attribute_is_an_attribute_error():
    try:
        graspopt.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("graspopt.no_such_name resolved")


def test_star_import_gives_every_name():
    names = loaded_after("from graspopt import *\nimport graspopt\n"
                         "assert all(n in globals() for n in graspopt.__all__)")
    assert "graspopt.planner" in names
