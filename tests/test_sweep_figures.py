"""Does a static figure predict holding? The AUC of the validation matrix's figures (quick, no simulation).

roc_auc against a brute-force count of the (held, dropped) pairs and scipy's Mann-Whitney U, its
closed forms, DeLong's interval against the pairwise structural components, the ROC curve's area;
figure_auc's orientation, groups, and what it leaves out; the summary's AUC section.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from graspopt.physics.sweep import (
    FIGURES,
    Z95,
    figure_auc,
    plot_roc,
    roc_auc,
    roc_curve,
    summarize,
    summary_table,
)


def _pairs(held, dropped):
    """psi[i, j] = 1 if held i scores above dropped j, 1/2 on a tie, else 0 (the definition, pair by pair)."""
    return np.array([[1.0 if x > y else 0.5 if x == y else 0.0 for y in dropped] for x in held])


@pytest.mark.parametrize("seed", range(6))
def test_auc_is_the_pairwise_count_and_scipys_mann_whitney(seed):
    from scipy.stats import mannwhitneyu

    rng = np.random.default_rng(seed)
    m, n = rng.integers(2, 30, size=2)
    held = rng.integers(0, 6, size=m).astype(float) + 0.5 * rng.integers(0, 2)  # many ties
    dropped = rng.integers(-2, 5, size=n).astype(float)
    auc, _, _ = roc_auc(held, dropped)
    assert auc == pytest.approx(_pairs(held, dropped).mean(), rel=1e-12, abs=1e-12)
    assert auc == pytest.approx(mannwhitneyu(held, dropped).statistic / (m * n), rel=1e-12, abs=1e-12)


def test_auc_closed_forms():
    assert roc_auc([3.0, 4.0, 5.0], [0.0, 1.0])[0] == 1.0  # perfect separation
    assert roc_auc([0.0, 1.0], [3.0, 4.0, 5.0])[0] == 0.0  # reversed
    assert roc_auc([2.0, 2.0, 2.0], [2.0, 2.0]) == (0.5, 0.5, 0.5)  # identical: every pair a tie, no spread
    lo, hi = roc_auc([3.0, 4.0, 5.0], [0.0, 1.0])[1:]
    assert (lo, hi) == (1.0, 1.0)  # every component 1: DeLong's variance is 0
    assert roc_auc([1.0], [0.0]) == (1.0, None, None)  # too few runs for a variance
    # -inf (a grasp that cannot hold its weight) is the lowest score, ties with itself
    assert roc_auc([0.0, -math.inf], [-math.inf, -math.inf])[0] == pytest.approx(0.5 + 0.5 * 0.5)


def test_bad_scores_are_refused_by_name():
    with pytest.raises(ValueError, match="held=.*not NaN"):
        roc_auc([1.0, math.nan], [0.0])
    with pytest.raises(ValueError, match="held: 0 scores, dropped: 1: the AUC needs at least one of each"):
        roc_auc([], [0.0])


@pytest.mark.parametrize("seed", range(4))
def test_delong_interval_from_the_pairwise_components(seed):
    rng = np.random.default_rng(10 + seed)
    held = np.round(rng.normal(1.0, 1.0, size=17), 1)
    dropped = np.round(rng.normal(0.0, 1.0, size=11), 1)
    psi = _pairs(held, dropped)
    v, w = psi.mean(axis=1), psi.mean(axis=0)  # DeLong's structural components, by definition
    auc = psi.mean()
    se = math.sqrt(np.var(v, ddof=1) / len(held) + np.var(w, ddof=1) / len(dropped))
    got = roc_auc(held, dropped)
    assert got[0] == pytest.approx(auc, abs=1e-12)
    assert got[1] == pytest.approx(max(0.0, auc - Z95 * se), abs=1e-12)
    assert got[2] == pytest.approx(min(1.0, auc + Z95 * se), abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_the_roc_curves_area_is_the_auc(seed):
    rng = np.random.default_rng(20 + seed)
    held = rng.integers(0, 8, size=25).astype(float)
    dropped = rng.integers(-3, 5, size=13).astype(float)
    fpr, tpr = roc_curve(held, dropped)
    assert (fpr[0], tpr[0], fpr[-1], tpr[-1]) == (0.0, 0.0, 1.0, 1.0)
    assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
    area = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2.0))  # trapezoids: a tie is a diagonal step
    assert area == pytest.approx(roc_auc(held, dropped)[0], abs=1e-12)


def _rec(hand, controller, held, max_eps, capacity, fc_eps, *, weight_held=True, error=None):
    figures = {"max_eps": max_eps, "capacity_ratio": capacity, "ferrari_canny": fc_eps,
               "force_closure": None if fc_eps is None else fc_eps > 0, "weight_held": weight_held}
    return {"id": f"{hand}{controller}{held}{max_eps}{capacity}{fc_eps}", "scene": hand[0], "hand": hand,
            "controller": controller, "design": "nominal", "varied": None, "params": {"mass": 0.1}, "held": held,
            "max_drift_m": 1e-4 if held else None, "max_slip_m": 1e-5, "plannable": True, "error": error,
            "figures": figures, "figure_errors": {}}


def _records():
    return [
        _rec("h1", "a", True, 1.0, 9.0, 0.3),
        _rec("h1", "a", True, 2.0, 8.0, 0.1),
        _rec("h1", "b", False, 3.0, 2.0, 0.2),
        _rec("h1", "b", False, None, None, 0.2, weight_held=False),  # cannot hold its weight: the worst
        _rec("h2", "a", True, 2.5, 5.0, 0.0),
        _rec("h2", "b", False, 1.5, 6.0, 0.4),
        _rec("h2", "b", True, None, None, None, weight_held=None),  # figures failed: left out
        _rec("h2", "a", False, 9.0, 0.1, 0.1, error="X: the cell did not run"),  # an error: left out
    ]


def _by_brute_force(records, figure):
    """The oriented AUC of ``figure`` over ``records`` pair by pair, written from the definition."""
    higher = FIGURES[figure].higher_holds

    def score(r):
        v = r["figures"][figure]
        if v is None:
            return -math.inf if figure in ("max_eps", "capacity_ratio") and r["figures"]["weight_held"] is False \
                else None
        return float(v) if higher else -float(v)

    ok = [(r["held"], score(r)) for r in records if r["error"] is None and score(r) is not None]
    held = [s for h, s in ok if h]
    dropped = [s for h, s in ok if not h]
    return (_pairs(held, dropped).mean() if held and dropped else None), len(held), len(dropped)


@pytest.mark.parametrize("figure", list(FIGURES))
def test_figure_auc_orientation_groups_and_what_is_left_out(figure):
    records = _records()
    rows = {(r["hand"], r["controller"]): r for r in figure_auc(records, figure)}
    assert set(rows) == {("all", "all"), ("h1", "all"), ("h2", "all"), ("all", "a"), ("h1", "a"), ("h2", "a"),
                         ("all", "b"), ("h1", "b"), ("h2", "b")}
    for (hand, controller), row in rows.items():
        group = [r for r in records if hand in ("all", r["hand"]) and controller in ("all", r["controller"])]
        held = [r for r in group if r["error"] is None]
        if not (any(r["held"] for r in held) and any(not r["held"] for r in held)):
            continue
        expected, m, n = _by_brute_force(group, figure)
        if m and n:
            assert row["auc"] == pytest.approx(expected, abs=1e-12), (hand, controller)
        assert (row["held"], row["dropped"]) == (m, n)
        assert row["higher_holds"] is FIGURES[figure].higher_holds
    overall = rows["all", "all"]
    assert overall["missing"] == 1  # the record whose figures failed; the error record is not counted at all
    assert overall["unholdable"] == (1 if figure in ("max_eps", "capacity_ratio") else 0)
    # h1's held runs have lower max eps and higher capacity than its dropped ones (one unholdable): 1
    if figure in ("max_eps", "capacity_ratio"):
        assert rows["h1", "all"]["auc"] == 1.0
    assert figure_auc(records, figure, per_controller=False)[0] == overall
    assert len(figure_auc(records, figure, per_controller=False)) == 3


def test_figure_auc_refuses_an_unknown_figure():
    with pytest.raises(ValueError, match=r"figure='eps': must be one of max_eps, capacity_ratio"):
        figure_auc(_records(), "eps")


def test_the_summary_has_an_auc_section():
    records = _records()
    summary = summarize(records)
    assert summary["auc"] == [row for f in FIGURES for row in figure_auc(records[:-1], f)]
    json.dumps(summary, allow_nan=False)
    table = summary_table(summary)
    assert "ROC AUC of held against dropped runs" in table
    (line,) = [x for x in table.splitlines() if x.startswith("h1 ") and " all " in x]
    assert "1.00" in line  # h1's max eps and capacity ratio separate perfectly
    assert "cannot hold its weight (ranked worst): max_eps 1, capacity_ratio 1" in table


def test_plot_roc_draws_each_figure_with_labelled_axes():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    lines = plot_roc(ax, _records())
    assert len(lines) == len(FIGURES)
    assert "[-]" in ax.get_xlabel() and "[-]" in ax.get_ylabel()
    auc = figure_auc(_records(), "max_eps")[0]["auc"]
    assert lines[0].get_label().startswith(f"max_eps: AUC {auc:.2f}")
    scored = []  # max eps, oriented (lower holds), a grasp that cannot hold its weight the worst
    for r in _records()[:-1]:
        eps = r["figures"]["max_eps"]
        if eps is not None or r["figures"]["weight_held"] is False:
            scored.append((r["held"], -math.inf if eps is None else -eps))
    fpr, tpr = roc_curve([s for h, s in scored if h], [s for h, s in scored if not h])
    np.testing.assert_allclose(lines[0].get_xdata(), fpr)
    np.testing.assert_allclose(lines[0].get_ydata(), tpr)
    assert plot_roc(ax, _records(), ["ferrari_canny"], hand="h2", controller="b") == []  # no dropped and held pair
    plt.close(fig)
