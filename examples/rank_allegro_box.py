"""Rank candidate Allegro grasps of a box: the paper's plan objective against the Ferrari-Canny epsilon.

1. ``graspopt.candidates``: n candidate grasps of the Allegro hand on a 5 x 5 x 10 cm, 100 g box
   in front of its palm (random pre-shapes around ``q_home``, the box shifted by up to 1 cm and
   turned by up to 0.3 rad for each; the hand's IK puts the fingertips on it);
2. ``CandidateSet.to_dataset``: the candidates as a grasp data set (``graspopt.dataset``);
3. ``graspopt.rank``: the paper's min-max plan of each grasp against the box's weight (per-grasp
   status and objective, the plan's max eps: lower is better);
4. ``graspopt.metrics`` (computed by the same workers): the classic Ferrari-Canny epsilon of each
   grasp (larger is better);
5. a PNG: objective against epsilon, the Spearman rank correlation in the title, the grasps the
   two rankings disagree on marked.

    python examples/rank_allegro_box.py [--n 100000] [--quick] [--seed 0] [--out rank_allegro_box]

Needs the ``[rank]`` extra (pyarrow, Dask). ``--n 100000 --workers 2`` took 9 min 14 s on a
2-core machine (the IK 1.6 ms a candidate; the metrics, qhull in 6-D, most of the rest); its
results are in docs/dataset.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import graspopt as go
from graspopt.status import ACCEPTED

#: the box, in the Allegro's base frame (palm facing +x, fingers along +z): m
BOX = {"center": [0.10, 0.01, 0.03], "size": [0.05, 0.05, 0.10]}
MASS = 0.1  # kg
CONTACT = {"model": "soft", "mu": 0.8, "torsion": 0.005, "f_nom": 1.0, "f_crush": 15.0, "alpha": 1.0, "beta": 0.02}
#: rankings "disagree" on a grasp when its percentile ranks (best first) differ by more than this
DISAGREE = 0.5


def sample(n: int, seed: int, progress: bool = True) -> go.CandidateSet:
    """n candidate grasps of the Allegro hand on the box (see the module's notes)."""
    hand = go.Hand.allegro()
    box = go.Box(BOX["center"], np.eye(3), BOX["size"])
    return go.candidates(hand, box, n, seed, mass=MASS, object_shift=0.01, object_tilt=0.3, progress=progress,
                         **CONTACT)


def agreement(objective: np.ndarray, epsilon: np.ndarray) -> tuple[float, np.ndarray]:
    """Spearman's rho of the two qualities and where they disagree.

    Lower objective is better, higher epsilon is better, so agreeing rankings give rho < 0.
    A grasp is a disagreement when its percentile rank (0 best, 1 worst) by objective and by
    epsilon differ by more than ``DISAGREE``.
    """
    from scipy.stats import rankdata, spearmanr

    m = len(objective)
    rho = float(spearmanr(objective, epsilon).statistic) if m > 1 else float("nan")
    r_obj = (rankdata(objective) - 1) / max(m - 1, 1)
    r_eps = (rankdata(-epsilon) - 1) / max(m - 1, 1)
    return rho, np.abs(r_obj - r_eps) > DISAGREE


def plot_agreement(objective: np.ndarray, epsilon: np.ndarray, path: Path, n_unplanned: int = 0) -> dict[str, Any]:
    """Save the figure: plan objective (max eps) against the Ferrari-Canny epsilon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rho, bad = agreement(objective, epsilon)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.scatter(epsilon[~bad], objective[~bad], s=4, alpha=0.4, color="tab:blue", label="rankings agree")
    ax.scatter(epsilon[bad], objective[bad], s=10, marker="x", color="tab:red",
               label=f"rankings disagree ({int(bad.sum())}: percentile ranks > {DISAGREE:g} apart)")
    ax.set_xlabel("Ferrari-Canny epsilon [-] (higher is better)")
    ax.set_ylabel("plan objective: max eps [-] (lower is better)")
    if len(objective) and objective.min() > 0 and objective.max() > 10 * objective.min():
        from graspopt.plotting import log_scale_readable

        log_scale_readable(ax, "y")  # max eps spans decades: near-slip grasps reach 1e4
    extra = f"\n{n_unplanned} grasps without a plan (infeasible or not certified) not shown" if n_unplanned else ""
    ax.set_title(f"Allegro on a box: {len(objective)} grasps, Spearman rho = {rho:+.3f}{extra}", fontsize=9)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return {"spearman_rho": rho, "n_disagree": int(bad.sum()), "plot": str(path)}


def main(n: int = 100_000, seed: int = 0, out: str | Path = "rank_allegro_box",
         progress: bool = True, workers: int | None = None) -> dict[str, Any]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cs = sample(n, seed, progress)
    summary: dict[str, Any] = {"n": n, "n_ok": cs.n_ok, "n_failed": cs.n_failed, "failures": cs.failures,
                               "ik_ms_per_candidate": 1e3 * cs.seconds_per_sample}
    print(f"{cs.n_ok} of {n} candidates ({cs.n_failed} failed: {cs.failures}); "
          f"IK {summary['ik_ms_per_candidate']:.2f} ms a candidate")
    dataset = cs.to_dataset(out / "dataset", overwrite=True)
    # the plans and the metrics of every grasp, on a local Dask cluster
    ranked = go.rank(dataset, out / "ranked", workers=workers, metrics=True, progress=progress)
    table = ranked.table()  # sorted by grasp_id, which is the candidate's sample index
    if not np.array_equal(table.column("grasp_id").to_numpy(), cs.sample):
        raise SystemExit("graspopt.rank returned other grasp ids than the data set's")
    objective = table.column("objective").to_numpy()
    planned = np.isin(np.array(table.column("status").to_pylist()), ACCEPTED) & np.isfinite(objective)
    # Ferrari-Canny's epsilon (L1; torques over each grasp's largest contact distance: graspopt.metrics)
    epsilon = table.column("epsilon_L1").to_numpy()
    keep = planned & np.isfinite(epsilon)
    summary.update(plot_agreement(objective[keep], epsilon[keep], out / "objective_vs_ferrari_canny.png",
                                  n_unplanned=int((~keep).sum())))
    summary["n_planned"] = int(planned.sum())
    summary["n_force_closure"] = int((epsilon > 0).sum())
    print(f"Spearman rho {summary['spearman_rho']:+.3f} over {int(keep.sum())} grasps; "
          f"{summary['n_disagree']} disagreements; figure {summary['plot']}")
    return summary


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100_000, help="candidates to sample (default 100000)")
    parser.add_argument("--quick", action="store_true", help="a small run: 200 candidates")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="rank_allegro_box", help="output folder")
    parser.add_argument("--workers", type=int, help="local Dask workers (default: one a core)")
    args = parser.parse_args()
    main(n=200 if args.quick else args.n, seed=args.seed, out=args.out, workers=args.workers)
