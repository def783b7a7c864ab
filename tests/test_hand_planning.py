"""plan_forces on real hand models: torque limits as constraints of the SOCP."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import tightened_torque_limits

from graspopt import Cylinder, Hand, InfeasibleGraspError, Sphere, plan_forces

PARAMS = dict(mu=0.8, torsion=0.005, f_nom=1.0, f_crush=20.0, beta=0.01)
G = 9.81


@pytest.fixture(scope="module")
def salisbury() -> Hand:
    return Hand.salisbury()


@pytest.fixture(scope="module")
def allegro() -> Hand:
    # the URDF's 15 N*m efforts are far above the real actuators (~0.7 N*m)
    return Hand.allegro().with_torque_limits(np.full(16, 0.7))


SCENES = {
    "salisbury": [Sphere([0.0, 0.0, 0.105], 0.03), Cylinder([0.0, 0.0, 0.10], [0, 1, 0], 0.02, 0.08)],
    "allegro": [Sphere([0.10, 0.01, 0.03], 0.035), Cylinder([0.10, 0.01, 0.03], [0, 0, 1], 0.03, 0.12)],
}


@pytest.mark.parametrize("which, index", [("salisbury", 0), ("salisbury", 1), ("allegro", 0), ("allegro", 1)])
def test_hand_holds_object_weight_within_torque_limits(which, index, request):
    hand: Hand = request.getfixturevalue(which)
    obj = SCENES[which][index]
    q = hand.grasp_configuration(obj)
    assert np.abs(hand.fingertip_gaps(q, obj)).max() < 1e-4
    grasp = hand.grasp(q, obj, **PARAMS)
    weight = np.array([0.0, 0.0, -0.1 * G, 0.0, 0.0, 0.0])  # 100 g, moments about its centre
    plan = plan_forces(grasp, weight, hand=hand, q=q)
    assert plan.equilibrium_residual() < 1e-6
    assert plan.is_slip_safe() and plan.within_force_limits()
    assert plan.joint_torques is not None
    np.testing.assert_allclose(plan.joint_torques, hand.joint_torques(q, plan), atol=1e-9)
    assert np.all(np.abs(plan.joint_torques) <= hand.torque_limits * (1 + 1e-6))


def test_torque_limits_bind_then_make_the_grasp_infeasible(salisbury):
    obj = SCENES["salisbury"][0]
    q = salisbury.grasp_configuration(obj)
    grasp = salisbury.grasp(q, obj, **PARAMS)
    w = np.array([0.3, 0.0, -0.2 * G, 0.0, 0.004, 0.0])
    free, j, limits = tightened_torque_limits(salisbury, q, grasp, w)
    tight = salisbury.with_torque_limits(limits)
    bound = plan_forces(grasp, w, hand=tight, q=q)
    assert abs(bound.joint_torques[j]) <= limits[j] * (1 + 1e-6)
    assert bound.equilibrium_residual() < 1e-6 and bound.is_slip_safe()
    assert bound.objective > free.objective * (1 + 1e-4)
    # lower the limit until no plan exists; the error names that joint
    for _ in range(40):
        limits[j] *= 0.5
        try:
            plan_forces(grasp, w, hand=salisbury.with_torque_limits(limits), q=q)
        except InfeasibleGraspError as exc:
            assert exc.reason == "torque_limits"
            assert j in exc.details["joints"]
            assert salisbury.dof_names[j] in str(exc)
            break
    else:
        pytest.fail("the grasp stayed feasible with a vanishing torque limit")


def test_minimize_torques_lowers_torques_at_the_same_objective(salisbury):
    obj = SCENES["salisbury"][0]
    q = salisbury.grasp_configuration(obj)
    grasp = salisbury.grasp(q, obj, **PARAMS)
    w = np.array([0.0, 0.2, -0.1 * G, 0.002, 0.0, 0.0])
    plain = plan_forces(grasp, w, hand=salisbury, q=q)
    low = plan_forces(grasp, w, hand=salisbury, q=q, minimize_torques=True)
    assert low.objective == pytest.approx(plain.objective, rel=1e-5)
    scaled = lambda p: np.sum((p.joint_torques / salisbury.torque_limits) ** 2)  # noqa: E731
    assert scaled(low) <= scaled(plain) * (1 + 1e-6)


def test_hand_requires_q(salisbury):
    obj = SCENES["salisbury"][0]
    q = salisbury.grasp_configuration(obj)
    grasp = salisbury.grasp(q, obj, **PARAMS)
    with pytest.raises(ValueError, match="q=None"):
        plan_forces(grasp, np.zeros(6), hand=salisbury)


#: Two draws of an exploration (Salisbury hand, one joint's limit tightened until it binds) where
#: plan_forces' stage one ended "optimal_inaccurate" and it flagged the plan (10 of 150 draws):
#: (wrench, the limit of joint 7, the other joints' limit; N*m).  The slack limits matter: they scale
#: the model's torque rows (with 100 N*m elsewhere the same draws solve accurately)
BINDING_TORQUE_CASES = (
    ([0.21508254593675033, 2.047129690590013, -1.8975927374664554, -0.0020705624997733266,
      -0.0028464889875551972, -0.0055385575560797685], 0.1799877158508257, 92.07270632197748),
    ([0.3191600350877722, 1.2253408579936826, 0.5560626884800128, -0.0019772207136556463,
      -0.004414153782702644, -0.005480586298230976], 0.2106908147687, 114.42355570717446),
)


def _binding_case(hand, case: int):
    """(wrench, q, grasp, limits, the hand with them) of BINDING_TORQUE_CASES[case]: the Salisbury hand on
    a 30 mm ball."""
    w, limit, others = BINDING_TORQUE_CASES[case]
    ball = Sphere(center=[0, 0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    limits = np.full(hand.nv, others)
    limits[7] = limit
    return np.array(w), q, grasp, limits, hand.with_torque_limits(limits)


@pytest.mark.parametrize("case", range(len(BINDING_TORQUE_CASES)))
def test_plan_forces_with_a_binding_torque_limit_is_certified_not_flagged(salisbury, case):
    """Where the cvxpy model's solve is inaccurate at a binding joint limit, plan_forces finishes with
    the direct-Clarabel backend (torque rows included) and its checks: "optimal", at the native
    backend's optimum (1e-6), every joint within its limit (before: flagged "solver_inaccurate")."""
    from helpers import plan_defects

    from graspopt import ForcePlanner

    w, q, grasp, limits, tight = _binding_case(salisbury, case)
    plan = plan_forces(grasp, w, hand=tight, q=q)
    assert plan.status == "optimal", plan.info
    assert plan_defects(plan, grasp, w) == []
    assert np.all(np.abs(plan.joint_torques) <= limits * (1 + 1e-9) + 1e-12)
    assert abs(plan.joint_torques[7]) == pytest.approx(limits[7], rel=1e-6)  # the limit binds
    native = ForcePlanner(grasp, backend="native", hand=tight, q=q).solve(w)
    assert plan.objective == pytest.approx(native.objective, rel=1e-6)


def test_plan_forces_rescue_after_a_solver_failure_keeps_the_hand(salisbury, monkeypatch):
    """When cvxpy's solve fails outright, the direct backend's plan with the torque rows is checked
    against the joint limits and carries its joint torques, as any plan with a hand does."""
    from graspopt import SolverError
    from graspopt import planner as planner_module

    w, q, grasp, limits, tight = _binding_case(salisbury, 0)

    def fail(*args, **kwargs):
        raise SolverError("forced failure of the cvxpy solve")

    monkeypatch.setattr(planner_module, "solve_problem", fail)
    plan = plan_forces(grasp, w, hand=tight, q=q)
    assert plan.status == "optimal" and plan.info["certified"] == "direct", plan.info
    assert plan.joint_torques is not None
    assert np.allclose(plan.joint_torques, tight.torque_map(q, grasp) @ plan.contact_vector)
    assert np.all(np.abs(plan.joint_torques) <= limits + 1e-9)


def test_a_zero_dimensional_array_is_one_value_for_every_finger(salisbury):
    """Hand.grasp(..., torsion=np.array(0.004)) raised TypeError (len() of a 0-d array): it is a number."""
    ball = Sphere([0.0, 0.0, 0.105], 0.03)
    q = salisbury.grasp_configuration(ball)
    plain = salisbury.grasp(q, ball, **PARAMS)
    arrays = salisbury.grasp(q, ball, **{key: np.array(v) for key, v in PARAMS.items()})
    assert [c.k_torsion for c in arrays.contacts] == [c.k_torsion for c in plain.contacts]
    assert [c.mu for c in arrays.contacts] == [c.mu for c in plain.contacts] == [0.8] * 3
    with pytest.raises(ValueError, match="torsion=.*real"):
        salisbury.grasp(q, ball, **dict(PARAMS, torsion=np.complex128(0.004)))
