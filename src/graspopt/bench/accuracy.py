"""The accuracy section: :func:`graspopt.solve_single_finger` (a cone program) against the closed form."""

from __future__ import annotations

from typing import Any

import numpy as np

from graspopt.bench.cases import accuracy_case
from graspopt.bench.reference import closed_form_normal_force
from graspopt.bench.timing import progress_bar
from graspopt.single_finger import solve_single_finger

__all__ = ["accuracy_section"]


def accuracy_section(rng: np.random.Generator, n: int, progress: bool) -> dict[str, Any]:
    """Max relative error of f_n over ``n`` random single-finger cases, per regime."""
    errors: dict[str, list[float]] = {"a": [], "b": [], "c": [], "crush": []}
    worst: dict[str, Any] | None = None
    with progress_bar(n, "accuracy", progress) as bar:
        for i in range(n):
            contact, load, m, kind = accuracy_case(rng, i)
            want = closed_form_normal_force(contact, load, m)
            got = solve_single_finger(contact, load, m).normal_force
            err = abs(got - want) / max(abs(want), 1e-12)
            errors[kind].append(err)
            if worst is None or err > worst["rel_error"]:
                worst = {"rel_error": err, "regime": kind, "model": contact.model, "f_t": load, "m": m,
                         "closed_form": want, "cone_program": got}
            bar.update()
    every = [e for v in errors.values() for e in v]
    return {
        "n_cases": n,
        "max_rel_error": max(every) if every else None,
        "median_rel_error": float(np.median(every)) if every else None,
        "by_regime": {k: {"n": len(v), "max_rel_error": max(v) if v else None} for k, v in errors.items()},
        "worst_case": worst,
        "quantity": "normal force f_n, |cone - closed| / closed",
    }
