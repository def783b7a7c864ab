"""The closed loop on the Salisbury hand: fingertip F/T readings -> GraspController -> joint torques.

Every tick the controller estimates each contact from its fingertip sensor, the
external wrench from equilibrium, re-plans with a ForcePlanner and returns the
joint torques to command.  Here the "robot" is a quasi-static model: the fingers
apply the last command plus the share of any unbalanced load that their
compliance passes through (as in graspopt.experiments.salisbury_grasp_loop), and
the sensors read that, with noise.  The object is pushed sideways by a 1 Hz,
0.5 N sinusoid on top of its weight.

    python examples/closed_loop.py [--ticks 500] [--rate 500]
"""

from __future__ import annotations

import argparse

import numpy as np

import graspopt as go
from graspopt.sensing import sensor_reading


def main(ticks: int = 500, rate: float = 500.0, seed: int = 0) -> dict[str, float]:
    hand = go.Hand.salisbury()
    ball = go.Sphere(center=[0.0, 0.0, 0.105], radius=0.03)  # a 100 g ball, r = 30 mm
    q = hand.grasp_configuration(ball)  # IK from the hand's pre-shape q_home
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    planner = go.ForcePlanner(grasp, hand=hand, q=q)  # built once, solves every tick
    controller = go.GraspController(hand, planner)

    rng = np.random.default_rng(seed)
    weight = np.array([0.0, 0.0, -0.1 * 9.81, 0.0, 0.0, 0.0])  # N, N*m about the ball's centre
    g_pinv = np.linalg.pinv(grasp.G)
    tips = hand.fingertip_placements(q)
    c_cmd = planner.solve(weight, q=q).contact_vector  # the first command
    flagged, min_margin, tick_s, torque_use = 0, np.inf, [], 0.0
    for step in range(ticks):
        w = weight + [0.5 * np.sin(2 * np.pi * step / rate), 0.0, 0.0, 0.0, 0.0, 0.0]
        c = c_cmd + g_pinv @ (-w - grasp.G @ c_cmd)  # what the fingers really apply (balances w)
        actual = go.ForcePlan.from_contact_vector(grasp, w, c, status="applied", solve_time=0.0)
        min_margin = min(min_margin, float(actual.margins.min()))
        forces, moments = grasp.world_wrenches(c)
        readings_f, readings_m = np.zeros((len(grasp), 3)), np.zeros((len(grasp), 3))
        for i, (tip, contact) in enumerate(zip(tips, grasp.contacts, strict=True)):
            R, p = tip.rotation, tip.translation  # fingertip frame in the world
            readings_f[i], readings_m[i] = sensor_reading(R.T @ (contact.position - p), R.T @ contact.normal,
                                                          R.T @ forces[i], float(moments[i] @ contact.normal))
        readings_f += rng.normal(scale=0.005, size=readings_f.shape)  # 5 mN sensor noise
        command = controller.tick(q, readings_f, readings_m)  # never raises: flags say what went wrong
        flagged += not command.ok
        tick_s.append(command.tick_time)
        torque_use = max(torque_use, float(np.max(np.abs(command.joint_torques) / hand.torque_limits)))
        if not command.held:
            c_cmd = command.plan.contact_vector  # sent to the actuators as joint_torques
    summary = {"ticks": ticks, "flagged": flagged, "min_margin_N": min_margin,
               "median_tick_ms": 1e3 * float(np.median(tick_s)), "max_torque_use": torque_use}
    print(f"{ticks} ticks at {rate:g} Hz: {flagged} flagged, smallest slip margin {min_margin:.3g} N "
          f"(> 0: no finger slipped), largest torque {torque_use:.0%} of its limit, "
          f"median tick {summary['median_tick_ms']:.2f} ms")
    return summary


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument("--rate", type=float, default=500.0, help="control rate, Hz")
    args = parser.parse_args()
    main(args.ticks, args.rate)
