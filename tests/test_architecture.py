"""docs/architecture.md kept true: each layer imports (at module level) only from layers above it.

Function-level imports are allowed to reach down (a planner's optional cvxpy diagnosis, the
CLI's commands): they do not make the import graph cyclic at import time.
"""

from __future__ import annotations

import ast
from pathlib import Path

import graspopt

SRC = Path(graspopt.__file__).parent

#: the layers of docs/architecture.md, top (0) to bottom; a module is matched by its longest prefix
LAYERS: dict[str, int] = {
    "_validate": 0, "_linalg": 0, "_jit": 0, "exceptions": 0, "status": 0,
    "contact": 1, "grasp": 1, "analytic": 1, "layout": 1,
    "problem": 2, "certificate": 2, "_certificate_kernels": 2,
    "solution": 3,
    "solvers": 4, "kernels": 4,
    "planner": 5, "force_planner": 5, "batch": 5, "capacity": 5, "baseline": 5, "socp": 5, "diagnosis": 5,
    "single_finger": 5, "metrics": 5,
    "robot": 6, "sampling": 6,
    "sensing": 7,
    "control": 8,
    "sim": 9, "experiments": 9, "physics": 9,
    "scene": 10, "dataset": 10, "ranking": 10, "cli": 10, "compile": 10, "plotting": 10, "bench": 10, "testing": 10,
    "__init__": 10, "__main__": 10,
}


def _layer(module: str) -> int:
    head = module.split(".")[0]
    assert head in LAYERS, f"graspopt.{module} is in no layer of docs/architecture.md (add it there and here)"
    return LAYERS[head]


def _module_level_imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in tree.body:  # module level only (and not under `if TYPE_CHECKING:`)
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("graspopt"):
            out.append(node.module)
        elif isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.startswith("graspopt")]
    return [m.removeprefix("graspopt").lstrip(".") for m in out if m != "graspopt"]


def test_every_module_imports_only_from_its_layer_or_above() -> None:
    wrong = []
    for path in sorted(SRC.rglob("*.py")):
        module = ".".join(path.relative_to(SRC).with_suffix("").parts)
        own = _layer(module)
        for target in _module_level_imports(path):
            if target and _layer(target) > own:
                wrong.append(f"graspopt.{module} (layer {own}) imports graspopt.{target} (layer {_layer(target)})")
    assert not wrong, "\n".join(wrong)


def test_every_kernel_module_takes_njit_from_graspopt_jit() -> None:
    """A kernel compiled with numba's own njit would compile silently on a first use: every module
    takes njit / prange from graspopt._jit, whose import registers the compile notice."""
    wrong = []
    for path in sorted(SRC.rglob("*.py")):
        if path.name == "_jit.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "numba":
                if {a.name for a in node.names} & {"njit", "jit", "prange", "vectorize", "guvectorize"}:
                    wrong.append(str(path.relative_to(SRC)))
    assert not wrong, wrong
