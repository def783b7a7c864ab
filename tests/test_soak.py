"""A short soak: benchmarks/soak.py's code for ~3 s.

The >= 1e5-tick run is ``python benchmarks/soak.py`` (its numbers are in the benchmark notes);
this runs the same loops for 800 ticks per backend (ForcePlanner's default, and native):
ForcePlanner and GraspController (Salisbury hand) under NaN, jumps, flipped / zero / huge
normals, saturation and huge values.
"""

from __future__ import annotations

import pytest
from helpers import load_benchmark

#: a long battery: runs with `python -m pytest --full` (tests/conftest.py)
pytestmark = pytest.mark.long

#: A tick may not block: generous for a shared 2-core machine (a tick is ~0.1-5 ms; the first
#: of a new planner compiles nothing but can reach ~0.3 s), far below the 17 s tick an early soak run recorded.
MAX_TICK_S = 2.0


@pytest.fixture(scope="module")
def soak():
    return load_benchmark("soak")


@pytest.mark.parametrize("backend", [None, "native"])  # ForcePlanner's default, and the native solver
def test_short_soak(soak, backend) -> None:
    result = soak.run_soak(800, seed=1, backend=backend)
    print(f"\nsoak: {result['total_ticks']} ticks, {result['ticks_per_s']:.0f}/s, max tick {result['max_tick_s']}, "
          f"optimal checked {result['optimal']}, warnings {sum(result['warnings'].values())}")
    assert result["exceptions"] == []
    assert result["unsafe_optimal"] == []
    assert max(result["max_tick_s"].values()) < MAX_TICK_S, result["slowest_tick"]
    # the faults were exercised and flagged, and plans were checked, in both loops
    kinds = {key.split(":")[1] for key in result["status"]}
    assert set(soak.PLANNER_FAULTS) <= kinds and set(soak.SENSOR_FAULTS) <= kinds
    assert result["status"].get("planner:nan_wrench:bad_input", 0) > 0
    assert result["status"].get("planner:zero_normal:bad_input", 0) > 0
    assert not any(key.startswith("planner:nan") and key.endswith(":optimal") for key in result["status"])
    assert result["optimal"]["planner"] > 150 and result["optimal"]["controller"] > 75


# Unsafe "optimal" plans the 1e5-tick soak found (python benchmarks/soak.py, seed 0) on the native
# backend before main's 1725995 (the native backend checks force and torque limits before
# certifying), reduced to a few ticks: regression tests now.

# grasp seed 10005 (the suite's former random_grasp(default_rng(10005), 3), pinned in tests/data/
# regression_grasps.json as "soak_10005"); planner ticks 41715-41716 of
# the soak: the second tick's plan depends on the first (the tie-break weight is carried over)
_TWO_TICKS = [
    ([-0.8906911572247888, -0.2077688885690542, -0.2465137509176521, 0.06401371086982482, 0.024398916309190815,
      0.04928231963883042],
     [[0.0004986108157142113, -0.03569073382764004, -0.03588474923861032],
      [-0.024528405397600404, 0.040612089920600405, 0.019306365384350314],
      [0.04570643281509904, -0.010044854570200771, -0.015418306287688638]],
     [[-0.04024326700463936, 0.7440103277650559, 0.6669551046657693],
      [0.5085604346201074, -0.7724165248940217, -0.38044578642646426],
      [-0.9222246137729504, 0.21332178886361483, 0.3224834509666503]]),
    ([-0.9843775653514277, -0.21246293971393695, -0.43751090841668516, 0.04579808213744599, -0.006118376353241051,
      0.01779267260843452],
     [[-0.0018447109697220369, 0.007881313201254715, -0.04765720932760757],
      [-0.02446699646108411, 0.04084863009593142, 0.018433661718818942],
      [0.04528079334085547, -0.010188683890605586, -0.016117735872184683]],
     [[-0.03241616075601788, 0.6826908194863773, 0.7299879707987376],
      [0.5196664164817266, -0.7669097700888741, -0.3765583887304476],
      [-0.9241721559501465, 0.1610003012894063, 0.3463881192407999]]),
]


def test_native_plan_within_crush_after_a_previous_tick() -> None:
    """Was 'optimal' with contact 1's f_n 1.2e-8 N above F_crush = 24.801611335 (the second of two
    ticks; a fresh planner was fine)."""
    from helpers import plan_defects, regression_case

    from graspopt import ForcePlanner

    planner = ForcePlanner(regression_case("soak_10005")[0], backend="native")
    for w, P, N in _TWO_TICKS:
        plan = planner.solve(w, P, N)
    assert plan.status != "optimal" or plan_defects(plan, plan.grasp, _TWO_TICKS[-1][0]) == []


def test_native_plan_within_torque_limits() -> None:
    """Was 'optimal' with thumb_joint2's torque 3.9e-9 N*m above its 0.7 N*m limit (clarabel: 3e-11,
    plan_forces: 2e-14)."""
    import numpy as np
    from test_grasp_controller import PARAMS

    from graspopt import ForcePlanner, Hand, Sphere
    from graspopt.solution import LIMIT_TOL

    hand = Hand.salisbury()
    ball = Sphere(center=[0.0, 0.0, 0.105], radius=0.03)
    q0 = hand.grasp_configuration(ball)
    grasp = hand.grasp(q0, ball, **PARAMS)
    # the soak's controller tick 10473 (a reading jump): the geometry and wrench it planned for
    q = [-0.01073872332914044, -0.36667940066499266, 0.9787397762943231, 0.009543146829067236, -0.3644195271077614,
         0.9760923149699414, 0.00028456030685828997, -0.46449348885822894, 0.9431321260722461]
    P = [[0.023213401581343995, 0.018913883063687523, 0.10337655208841424],
         [0.023204645284296176, -0.018775094743978704, 0.10294528131590928],
         [-0.029905444822886144, 4.2970418253743844e-05, 0.10301860123590592]]
    N = [[-0.7879610650014272, -0.6128074609838247, 0.05986965679185887],
         [-0.7794852233190624, 0.6263083797644118, 0.011857489789523022],
         [0.9991349054133204, 0.004436385145962116, -0.04134923544096279]]
    w = [-7.848568689615894, -0.04098404512658996, -1.9022059388759238, -0.0027139615970045456,
         -0.01454439789019625, -7.336308704376598e-05]
    plan = ForcePlanner(grasp, backend="native", hand=hand, q=q0).solve(w, P, N, q=q)
    assert plan.status != "optimal" or np.all(np.abs(plan.joint_torques) <= hand.torque_limits + LIMIT_TOL)
