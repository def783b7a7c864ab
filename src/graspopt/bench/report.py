"""The benchmark's outputs: JSON-safe values, the markdown report, the plots, the machine record."""

from __future__ import annotations

import importlib.metadata
import math
import os
import platform
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from graspopt.bench.methods import METHOD_LABELS, METHOD_STYLES, QP_KEYS

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.figure import Figure

__all__ = ["fmt", "json_safe", "library_versions", "machine_info", "markdown", "physics_markdown", "speed_figure",
           "write_plots"]


def json_safe(x: Any, keep_inf: bool = False) -> Any:
    """JSON-safe: non-finite floats become None (unless ``keep_inf``), numpy values Python ones."""
    if isinstance(x, dict):
        return {str(k): json_safe(v, keep_inf) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v, keep_inf) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist(), keep_inf)
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if keep_inf or math.isfinite(float(x)) else None
    return x


def machine_info() -> dict[str, Any]:
    """The machine and Python the run measured on."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        affinity = None
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor() or None, "cpu_count": os.cpu_count(),
            "cpus_available": affinity, "python": sys.version.split()[0],
            "python_implementation": platform.python_implementation()}


def library_versions() -> dict[str, str | None]:
    """Versions of graspopt and the libraries it times (None: not installed)."""
    out: dict[str, str | None] = {}
    for key, dist in (("graspopt", "graspopt"), ("numpy", "numpy"), ("scipy", "scipy"),
                      ("cvxpy", "cvxpy"), ("clarabel", "clarabel"), ("qpsolvers", "qpsolvers"),
                      ("osqp", "osqp"), ("daqp", "daqp"), ("pinocchio", "pin"), ("matplotlib", "matplotlib")):
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = None
    return out


def speed_figure(speed: dict[str, Any]) -> Figure:
    """The speed plot: time per plan against contacts, one line per method of ``speed["methods"]``
    (solid: median, with the method's marker; dotted, same colour: p99), styled by METHOD_STYLES."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 5.5))
    ax = fig.add_subplot()
    ks = speed["contacts"]
    for name, per_k in speed["methods"].items():
        xs = [k for k in ks if per_k.get(str(k), {}).get("median_us")]
        if not xs:
            continue
        ys = [per_k[str(k)]["median_us"] for k in xs]
        p99 = [per_k[str(k)]["p99_us"] for k in xs]
        style = METHOD_STYLES[name]
        ax.plot(xs, ys, ls="-", color=style["color"], marker=style["marker"], ms=6, mec="0.15", mew=0.6,
                label=METHOD_LABELS[name])
        # p99 as a thin dotted line of the same colour: shaded bands overlapped until unreadable
        ax.plot(xs, p99, ls=":", lw=1, color=style["color"])
    ax.axhline(1000.0, color="k", lw=0.8, ls="--", label="1 ms (1 kHz loop)")
    ax.set_yscale("log")
    ax.set_xticks(ks)  # contact counts are integers
    ax.set_xlabel("number of soft contacts [-]")
    ax.set_ylabel("time per plan [us] (solid: median, dotted: p99)")
    ax.set_title("graspopt: time per plan, new geometry every call")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return fig


def write_plots(out: Path, speed: dict[str, Any], quality: dict[str, Any]) -> list[str]:
    """speed.png (time per plan against contacts, :func:`speed_figure`) and quality.png (eps per
    grasp, QP loss) in ``out``; returns the file names."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    files = []
    speed_figure(speed).savefig(out / "speed.png", dpi=110)
    files.append("speed.png")

    fig = Figure(figsize=(11, 4.5))
    ax1, ax2 = fig.subplots(1, 2)
    mm = np.asarray(quality["_plot"]["minmax"], dtype=float)
    bo = np.asarray(quality["_plot"]["baseline"], dtype=float)
    if mm.size:
        finite = np.isfinite(bo)
        top = float(np.nanmax(np.concatenate([mm, bo[finite]]))) * 3.0 if finite.any() else 10.0
        low = max(float(np.min(mm[mm > 0])) / 3.0 if np.any(mm > 0) else 1e-3, 1e-6)
        ax1.scatter(np.maximum(mm[finite], low), np.maximum(bo[finite], low), s=6, alpha=0.5,
                    label="baseline eps finite (active contacts slip-safe)")
        if (~finite).any():
            ax1.scatter(np.maximum(mm[~finite], low), np.full((~finite).sum(), top), s=6, marker="x",
                        color="C3", label="baseline slips (eps = inf)")
        ax1.plot([low, top], [low, top], "k--", lw=0.8, label="equal (below: a passive contact slips)")
        ax1.set_xscale("log")
        ax1.set_yscale("log")
    ax1.set_xlabel("min-max plan: max_i eps_i [-]")
    ax1.set_ylabel("analytic-law baseline: max_i eps_i [-]")
    ax1.set_title("worst eps per grasp")
    ax1.legend(fontsize=7)
    loss = np.asarray(quality["_plot"]["qp_loss"], dtype=float)
    if loss.size:
        ax2.hist(np.log10(np.maximum(loss, 1e-6)), bins=40)
    ax2.set_xlabel("log10 (eps_qp - eps_socp) / eps_socp [-]")  # short: a long label was clipped
    ax2.set_ylabel("grasps [-]")
    ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set_title("ForcePlanner qp: objective loss vs SOCP (floor 1e-6)")
    fig.tight_layout()
    fig.savefig(out / "quality.png", dpi=110)
    files.append("quality.png")
    return files


def fmt(x: Any, digits: int = 3) -> str:
    """A number for the markdown tables (n/a, PASS / FAIL, inf, short floats)."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "PASS" if x else "FAIL"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "inf"
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.{digits - 1}e}"
        return f"{x:.{digits}g}"
    return str(x)


def markdown(result: dict[str, Any]) -> str:
    """bench.md from the result (every section but physics)."""
    m, v = result["machine"], result["versions"]
    acc, sp, tg, q = result["accuracy"], result["speed"], result["targets"], result["quality"]
    lines = [
        "# graspopt benchmark",
        "",
        f"Run {result['meta']['created']}, {'quick' if result['meta']['quick'] else 'full'} mode, "
        f"seed {result['meta']['seed']}, {result['meta']['wall_s']:.1f} s.",
        "",
        f"Machine: {m['platform']}, {m['cpu_count']} CPUs ({m['cpus_available']} available), "
        f"Python {m['python']}.",
        "Libraries: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".",
        "",
        "> Times are wall clock on a shared, noisy machine: absolute numbers vary from run to run;",
        "> only ratios within one run are meaningful (methods are timed interleaved, round-robin,",
        f"> {result['speed']['timing']}).",
        "",
        "## Accuracy: solve_single_finger vs the closed form",
        "",
        "| regime | cases | max relative error of f_n |",
        "|---|---:|---:|",
    ]
    for r, s in acc["by_regime"].items():
        lines.append(f"| {r} | {s['n']} | {fmt(s['max_rel_error'])} |")
    lines += [f"| **all** | {acc['n_cases']} | **{fmt(acc['max_rel_error'])}** |", ""]
    ks = sp["contacts"]
    lines += ["## Speed: time per plan, soft contacts, new geometry every call",
              "", "Median [us] (p99 [us]); n repetitions in the JSON.", "",
              "| method | " + " | ".join(f"k={k}" for k in ks) + " |",
              "|---|" + "---:|" * len(ks)]
    for name, per_k in sp["methods"].items():
        cells = []
        for k in ks:
            s = per_k.get(str(k), {})
            cells.append(f"{fmt(s.get('median_us'))} ({fmt(s.get('p99_us'))})" if s.get("median_us")
                         else "n/a")
        lines.append(f"| {METHOD_LABELS[name]} | " + " | ".join(cells) + " |")
    cf = sp["closed_form_per_contact"]
    lines += ["", f"Closed form per contact: scalar call {fmt(cf['scalar_call']['median_us'])} us median; "
              f"vectorised over {cf['vectorised_batch']['batch']} contacts "
              f"{fmt(cf['vectorised_batch']['per_contact_ns_median'])} ns per contact.", ""]
    if sp["optimal_ticks"]:
        lines += ["ForcePlanner plans with status optimal, per k, out of the "
                  f"{sp['pool_size']} ticks of the pool: "
                  + "; ".join(f"{METHOD_LABELS[n]}: {c}" for n, c in sp["optimal_ticks"].items()), ""]
    if sp["errors"]:
        lines += ["Errors: " + "; ".join(f"{k}: {e}" for k, e in sp["errors"].items()), ""]
    lines += [f"## Targets ({tg['contacts']} soft contacts, reference: cvxpy DPP + Clarabel, "
              f"median {fmt(tg['reference_median_us'])} us, p99 {fmt(tg['reference_p99_us'])} us)", "",
              "| method | median [us] | p99 [us] | speed-up | target | result | cold: median [us] (p99) | "
              "cold speed-up |", "|---|---:|---:|---:|---|---|---:|---:|"]
    for key, label in (("native", "ForcePlanner native, default (judged cold)"),
                       ("native_stage1", "ForcePlanner native, tie_break=False (judged cold)"),
                       ("clarabel", "ForcePlanner clarabel (one-solve tie-break)"),
                       ("clarabel_stage1", "ForcePlanner clarabel, tie_break=False"),
                       ("qp", "ForcePlanner qp (OSQP)"), ("qp_daqp", "ForcePlanner qp:daqp")):
        e = tg[key]
        target = f">= {e['speedup_target']:g}x" + (f", p99 < {e['p99_target_us']:g} us"
                                                    if e["p99_target_us"] else "")
        if key.startswith("qp"):
            target += (f", slip-safe ({fmt(e['slip_safe'])}; ticks without a plan, flagged: "
                       f"{e['unplanned_ticks']})")
        lines.append(f"| {label} | {fmt(e['median_us'])} | {fmt(e['p99_us'])} | "
                     f"{fmt(e['speedup'])} | {target} | {fmt(e['pass'])} | "
                     f"{fmt(e['cold_median_us'])} ({fmt(e['cold_p99_us'])}) | {fmt(e['cold_speedup'])} |")
    nat = result["native"]
    g, bt, tk, fu = nat["growth"], nat["batch"], nat["controller_tick"], nat["first_use"]
    nq = q["force_planner_native_vs_plan_forces"]
    lines += ["", "## graspopt's own solver (its targets)", "",
              "| target | measured | result |", "|---|---|---|",
              f"| 16 contacts <= {g['target']:g}x the 4-contact time (interleaved) | "
              f"{fmt(g['ratio_16_over_4'])}x ({fmt(g['stats']['native_k4']['median_us'])} vs "
              f"{fmt(g['stats']['native_k16']['median_us'])} us) | {fmt(g['pass'])} |",
              f"| plan_batch >= {bt['target']:g} plans/s (4 soft contacts, {bt['threads']} threads) | "
              f"{fmt(bt['plans_per_s'])} plans/s ({bt['grasps']} grasps, {bt['replanned']} re-planned; one "
              f"thread, alternated: {fmt(bt['plans_per_s_one_thread'])}, threads scale "
              f"{fmt(bt['thread_scaling'])}x) | "
              f"{fmt(bt['pass'])} |",
              f"| GraspController tick, Salisbury hand, p99 < {tk['target_p99_us']:g} us | median "
              f"{fmt(tk['median_us'])} us, p99 {fmt(tk['p99_us'])} us | {fmt(tk['pass'])} |",
              f"| first solve in a second process < {nat['targets']['first_solve_s']:g} s | "
              f"{fmt(fu.get('cached', {}).get('first_solve_s'))} s (numba compile, first process: "
              f"{fmt(fu.get('compile', {}).get('first_solve_s'))} s) | {fmt(nat['first_solve_pass'])} |",
              "",
              f"Native vs plan_forces on the quality grasps: {nq['n']} plans, max |relative difference| "
              f"{fmt(nq['objective_rel_diff_max'])}, {nq['within_1e-6']} within 1e-6, {nq['failures']} failures, "
              f"{nq['clarabel_fallbacks']} answers from the Clarabel fallback; plan_batch vs single calls: "
              f"{fmt(bt['single_call_max_rel_diff'])}.", ""]
    b, mm = q["baseline"], q["minmax"]
    lines += ["", tg["note"] + ".", "",
              f"## Quality: min-max plan vs the analytic-law baseline ({q['n_grasps']} random grasps)", "",
              f"{q['n_feasible']} grasps have a plan, {q['n_infeasible']} none (plan_forces raises). "
              f"{q['models']}; {q['wrench']}.", "",
              "| | min-max (plan_forces) | analytic-law baseline |", "|---|---:|---:|",
              f"| worst eps (max over grasps) | {fmt(mm['worst_eps'])} | {fmt(b['worst_eps'])} |",
              f"| worst finite eps | {fmt(mm['worst_eps'])} | {fmt(b['worst_finite_eps'])} |",
              f"| median eps | {fmt(mm['median_eps'])} | {fmt(b['median_eps'])} |",
              f"| grasps with eps = inf (an active contact slips) | 0 | {b['grasps_with_infinite_eps']} |",
              f"| grasps with a slip-unsafe contact (passive included) | "
              f"{mm['grasps_with_a_slipping_contact']} | {b['grasps_with_a_slipping_contact']} |",
              f"| slip-unsafe contacts | {mm['slip_unsafe_contacts']} | {b['slip_unsafe_contacts']} |",
              f"| margin min [N] | {fmt(mm['margins']['min'])} | {fmt(b['margins']['min'])} |",
              f"| margin median [N] | {fmt(mm['margins']['median'])} | {fmt(b['margins']['median'])} |",
              f"| crush-limited contacts | - | {b['crush_limited_contacts']} |",
              f"| feasible plans (slip-safe, in limits) | {q['n_feasible']} | {b['feasible_plans']} |",
              "",
              f"Baseline (max_iter {b['max_iter']}, all {q['n_grasps']} grasps): converged {b['converged']}, "
              f"not converged {b['not_converged']}; iterations median {fmt(b['iterations_median'])}, "
              f"max {b['iterations_max']}; law residual |f_n - law| median {fmt(b['law_residual_median'])} N, "
              f"max {fmt(b['law_residual_max'])} N. Baseline better than min-max: "
              f"{b['better_than_minmax']} (must be 0). On the {q['n_infeasible']} grasps without a plan the "
              f"baseline has {b['slip_unsafe_contacts_on_infeasible_grasps']} slip-unsafe contacts.", ""]
    r = q["eps_ratio_baseline_over_minmax"]
    lines += [f"eps ratio baseline / min-max where the baseline plan is feasible (slip-safe at every "
              f"contact, within [f_min, F_crush]; n = {r['n']}, >= 1 by optimality): min {fmt(r['min'])}, "
              f"median {fmt(r['median'])}, p90 {fmt(r['p90'])}.", ""]
    fpd = q["force_planner_clarabel_vs_plan_forces"]
    lines += ["## QP backend vs the SOCP", "",
              "| backend | n | failures | loss median | loss p95 | loss max | slip-unsafe contacts |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for key in QP_KEYS.values():
        qp = q[key]
        lines.append(f"| {qp['backend']} | {qp['n']} | {qp['failures']} | {fmt(qp['objective_loss_rel_median'])} | "
                     f"{fmt(qp['objective_loss_rel_p95'])} | {fmt(qp['objective_loss_rel_max'])} | "
                     f"{qp['slip_unsafe_contacts']} |")
    lines += ["",
              "Loss = (eps_qp - eps_socp) / eps_socp of max_i eps_i (true eps, eq. 3). ForcePlanner clarabel vs "
              f"plan_forces: max relative objective difference {fmt(fpd['objective_rel_diff_max'])} "
              f"over {fpd['n']} grasps, {fpd['failures']} failures.", "",
              "Plots: " + ", ".join(f"![{f}]({f})" for f in result["files"]["png"]), ""]
    return "\n".join(lines)


def physics_markdown(section: dict[str, Any]) -> str:
    """The physics section of bench.md."""
    lines = ["## Physics (MuJoCo closed loop)", "",
             f"{section['duration_s']:g} s simulated, control {section['control_rate_hz']:g} Hz, "
             f"{section['delay_ticks']} tick delay, physics 2 kHz.", ""]
    for key, sc in section["scenes"].items():
        lines += [f"Scene {key}: {sc['hand']}, {sc['disturbance']}.", "",
                  "| controller | held | drop at [s] | max drift [mm] | max slip [mm] | max torque use |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for name, r in sc["controllers"].items():
            drift = "-" if r["max_drift_m"] is None else f"{r['max_drift_m'] * 1e3:.3f}"
            drop = "-" if r["drop_time_s"] is None else f"{r['drop_time_s']:.3f}"
            lines.append(f"| {name} | {'yes' if r['held'] else 'no'} | {drop} | {drift} | "
                         f"{r['max_slip_m'] * 1e3:.3f} | {r['max_torque_use']:.0%} |")
        lines.append("")
    return "\n".join(lines)
