"""The graspopt command line and the scene format."""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import TWO_SIDED_SCENE

import graspopt
from graspopt import Contact, ForcePlan, Grasp, Hand, Sphere, cli, plan_forces, verdict
from graspopt.cli import main, plan_to_dict
from graspopt.layout import LIMIT_TOL
from graspopt.scene import demo_scene_path, load_scene

SCENE = TWO_SIDED_SCENE.split("[sweep]")[0]  # one level: no sweep


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_demo_runs_and_holds(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "thumb" in out and "verdict: HELD" in out
    assert "f_n [N]" in out and "margin" in out


def test_demo_json_is_consistent_with_the_library(capsys):
    assert main(["demo", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    scene = load_scene(demo_scene_path())
    first = data["results"][0]
    plan = plan_forces(scene.grasp, scene.wrench + first["amplitude"] * scene.sweep_wrench)
    assert first["objective"] == pytest.approx(plan.objective, rel=1e-9)
    assert [c["normal_force"] for c in first["contacts"]] == pytest.approx(plan.normal_forces, rel=1e-9)
    assert data["held"] is True and len(data["results"]) == len(scene.sweep_amplitudes)
    assert all(r["held"] for r in data["results"]) and data["sweep_wrench"] == scene.sweep_wrench.tolist()


@pytest.mark.parametrize("hand", ["salisbury", "allegro"])
def test_demo_on_hands_prints_joint_torques(hand, capsys):
    assert main(["demo", "--hand", hand]) == 0
    out = capsys.readouterr().out
    assert "joint torques" in out and "tau [N*m]" in out


def test_torque_table_shows_whole_joint_names():
    """The joint column is as wide as the longest name (it was cut at 16: 'finger_base_t...')."""
    from types import SimpleNamespace

    names = ("finger_base_to_proximal", "j2", "x" * 100)
    hand = SimpleNamespace(dof_names=names, torque_limits=np.array([1.0, 2.0, 4.0]))
    plan = SimpleNamespace(joint_torques=np.array([0.5, -1.0, 1.0]))
    lines = cli._torque_table(plan, hand).splitlines()  # type: ignore[arg-type]
    assert lines[1].split()[0] == "finger_base_to_proximal" and lines[2].split()[0] == "j2"
    assert lines[3].split()[0] == "x" * (cli.MAX_JOINT_NAME - 3) + "..."  # a hostile length is still cut
    assert len({len(line) for line in lines}) == 1  # the numbers line up under their headers
    assert lines[1].split()[1:] == ["0.5000", "1.000", "50.0%"]


def test_scene_round_trip(tmp_path, capsys):
    path = write(tmp_path, SCENE)
    assert main(["plan", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (result,) = data["results"]
    # the weight and the extra wrench are both in the planned wrench
    assert result["wrench"] == pytest.approx([0.5, 0.0, -0.2 * 9.81, 0.0, 0.01, 0.0])
    forces = np.array([c["force_world"] for c in result["contacts"]])
    moments = np.array([c["moment_world"] for c in result["contacts"]])
    positions = np.array([c["position"] for c in result["contacts"]])
    w = np.array(result["wrench"])
    assert np.allclose(forces.sum(axis=0) + w[:3], 0.0, atol=1e-6)
    assert np.allclose(np.cross(positions, forces).sum(axis=0) + moments.sum(axis=0) + w[3:], 0.0, atol=1e-6)
    assert [c["name"] for c in result["contacts"]] == ["left", "right", "below"]
    assert result["contacts"][1]["model"] == "point" and result["contacts"][1]["torsional_moment"] == 0.0
    # --objective overrides the file
    assert main(["plan", str(path), "--objective", "min_normal", "--json"]) == 0
    other = json.loads(capsys.readouterr().out)["results"][0]
    total = lambda r: sum(c["normal_force"] for c in r["contacts"])  # noqa: E731
    assert total(other) <= total(result) + 1e-6


def test_infeasible_scene(tmp_path, capsys):
    heavy = write(tmp_path, SCENE.replace("mass = 0.2", "mass = 20.0"))
    assert main(["plan", str(heavy)]) == 1
    assert "NOT HELD" in capsys.readouterr().out


def test_console_script_help_version_and_bad_args():
    for exe in ([sys.executable, "-m", "graspopt"], [sys.executable, "-m", "graspopt.cli"]):
        ok = subprocess.run([*exe, "--help"], capture_output=True, text=True, check=False)
        assert ok.returncode == 0 and "demo" in ok.stdout and "plan" in ok.stdout and "Exit status" in ok.stdout
        version = subprocess.run([*exe, "--version"], capture_output=True, text=True, check=False)
        assert version.returncode == 0 and version.stdout.strip() == f"graspopt {graspopt.__version__}"
        bad = subprocess.run([*exe, "demo", "--hand", "octopus"], capture_output=True, text=True, check=False)
        assert bad.returncode == 2 and "invalid choice" in bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1 and bad.stdout == ""
    assert graspopt.__version__ == importlib.metadata.version("graspopt")


def test_missing_command_is_one_line(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    # was "graspopt: error: graspopt: the following arguments are required: COMMAND": the name twice
    assert err == f"graspopt: error: a command is required ({', '.join(cli.COMMANDS)}); see graspopt --help\n"
    assert list(cli.COMMANDS) == ["demo", "plan", "bench", "simulate", "rank", "compile"]
    assert main(["--bogus"]) == 2
    assert capsys.readouterr().err == "graspopt: error: unrecognized arguments: --bogus (see graspopt --help)\n"
    assert main(["plan"]) == 2  # a subcommand's error says which subcommand
    assert capsys.readouterr().err.startswith("graspopt: error: plan: the following arguments are required: scene")


# --------------------------------------------------------------------------- the verdict


def one_point_contact(f_t: float, f_n: float, beta: float = 0.1):
    """A one-contact plan that balances its wrench exactly: only the limits decide the verdict."""
    grasp = Grasp([Contact(position=[0, 0, 0], normal=[0, 0, 1], mu=0.5, f_nom=1.0, f_crush=10.0,
                           model="point", beta=beta)])
    c = np.array([f_t, 0.0, f_n])  # local (f_t1, f_t2, f_n)
    return ForcePlan.from_contact_vector(grasp, -grasp.G @ c, c, status="optimal", solve_time=0.0)


def test_verdict_rule_on_the_slip_limit():
    inside = one_point_contact(0.4, 1.0)
    assert inside.is_held() and verdict(inside).reasons == ()
    # exactly on the cone (|f_t| = mu f_n, margin 0): on the slip boundary, held, named, eps finite
    edge = one_point_contact(0.5, 1.0)
    assert edge.margins[0] == 0.0 and edge.is_slip_safe() and edge.on_slip_boundary.tolist() == [True]
    assert edge.is_held() and verdict(edge).on_slip_boundary == ("contact 0",)
    assert edge.epsilon[0] == pytest.approx(0.1 / LIMIT_TOL, rel=1e-12)  # alpha |1 - 1| + beta / LIMIT_TOL
    # beta = 0 (alpha/beta = inf) admits the boundary itself: eps is finite there, the plan holds
    assert one_point_contact(0.5, 1.0, beta=0.0).is_held()
    # outside the cone, by more than the tolerance (independent check: mu f_n - |f_t| < 0)
    for f_t in (0.5 + 1e-8, 0.6, 5.0):
        plan = one_point_contact(f_t, 1.0)
        assert 0.5 * 1.0 - f_t < 0 and plan.margins[0] < 0
        assert not plan.is_held() and "slips" in verdict(plan).reasons[0]
    # the force limits
    assert "f_crush" in verdict(one_point_contact(0.1, 10.5)).reasons[0]
    assert one_point_contact(0.1, 10.0).is_held()


def test_verdict_on_the_slip_boundary_is_the_same_on_both_sides_of_zero():
    """A margin within LIMIT_TOL of the slip limit gets one verdict whatever side it rounds to: at
    margins -2e-13, 0 and +2e-13 N (f_t = mu f_n - margin sqrt(mu^2 + 1), checked independently) the
    plan holds, names the contact as on its slip boundary, and has the same finite eps,
    alpha |f_n - F_nom| + beta / LIMIT_TOL; is_held, the verdict and the CLI's JSON row agree.  Just
    beyond the band, -2 LIMIT_TOL slips (not held) and +2 LIMIT_TOL is an ordinary inside contact."""
    mu, f_n, beta = 0.5, 1.2, 0.1
    plans = {}
    for d in (-2e-13, 0.0, 2e-13, -2.0 * LIMIT_TOL, 2.0 * LIMIT_TOL):
        plan = one_point_contact(mu * f_n - d * np.hypot(mu, 1.0), f_n, beta)
        assert plan.margins[0] == pytest.approx(d, abs=1e-15)
        plans[d] = plan
        row = plan_to_dict(plan)["contacts"][0]
        assert row["on_slip_boundary"] == bool(plan.on_slip_boundary[0]) == (abs(d) <= LIMIT_TOL)
        assert plan.is_held() == verdict(plan).held == (d >= -LIMIT_TOL)
    edge = [plans[d] for d in (-2e-13, 0.0, 2e-13)]
    want = 1.0 * abs(f_n - 1.0) + beta / LIMIT_TOL
    for plan in edge:
        v = verdict(plan)
        assert v.held and v.reasons == () and v.on_slip_boundary == ("contact 0",)
        assert "on the slip boundary: contact 0" in str(v)
        assert plan.epsilon[0] == pytest.approx(want, rel=1e-12) and plan.objective == plan.epsilon[0]
    assert edge[0].epsilon[0] == edge[1].epsilon[0] == edge[2].epsilon[0]
    assert "slips" in verdict(plans[-2.0 * LIMIT_TOL]).reasons[0] and plans[-2.0 * LIMIT_TOL].epsilon[0] == np.inf
    inside = plans[2.0 * LIMIT_TOL]
    assert verdict(inside).on_slip_boundary == () and inside.epsilon[0] == pytest.approx(
        abs(f_n - 1.0) + beta / inside.margins[0], rel=1e-12)


def test_verdict_reads_the_same_limits_from_a_layout():
    """verdict(plan, layout=...) (ForcePlanner's per-tick form) gives the reasons the contacts give."""
    from graspopt.layout import Layout

    for f_t, f_n in ((0.4, 1.0), (0.5, 1.0), (0.6, 1.0), (0.1, 10.5), (0.1, 0.0)):
        plan = one_point_contact(f_t, f_n)
        assert verdict(plan, layout=Layout.from_grasp(plan.grasp)) == verdict(plan)


def test_verdict_checks_equilibrium_and_finiteness():
    plan = one_point_contact(0.1, 1.0)
    off = ForcePlan.from_contact_vector(plan.grasp, plan.wrench + [0, 0, 1e-3, 0, 0, 0], plan.contact_vector,
                                        status="optimal", solve_time=0.0)
    assert not off.is_held() and "equilibrium" in verdict(off).reasons[0]
    nan = ForcePlan.from_contact_vector(plan.grasp, plan.wrench, [np.nan, 0.0, 1.0], status="optimal",
                                        solve_time=0.0)
    assert not nan.is_held()


def test_verdict_refuses_a_malformed_plan_by_name():
    """A hand-built plan whose arrays do not fit its grasp is refused with a ValueError naming the field
    (the verdict's compiled pass reads them by the grasp's shape, so it must never see a wrong one)."""
    import dataclasses

    plan = one_point_contact(0.1, 1.0)
    for field, value, words in (("contact_vector", np.zeros(5), "contact_vector shape (5,)"),
                                ("wrench", np.zeros(3), "wrench shape (3,)"),
                                ("margins", np.zeros(2), "plan.margins: shape (2,)"),
                                ("epsilon", np.zeros(0), "plan.epsilon: shape (0,)"),
                                ("normal_forces", np.zeros((1, 1)), "plan.normal_forces: shape (1, 1)")):
        bad = dataclasses.replace(plan, **{field: value})
        with pytest.raises(ValueError, match=re.escape(words)):
            verdict(bad)
    with pytest.raises(ValueError, match="do not fit the grasp's G"):
        dataclasses.replace(plan, contact_vector=np.zeros(7)).equilibrium_residual()
    # figures of the wrong length never reach the compiled max eps (the numpy rule decides, or refuses)
    from graspopt.layout import ContactFigures, Layout

    layout = Layout.from_grasp(plan.grasp)
    two = ContactFigures(np.ones(2), np.zeros((2, 2)), np.zeros(2), np.ones(2), np.ones(2))
    with pytest.raises(IndexError):
        layout.max_eps(two)
    with pytest.raises(IndexError):
        layout.figures(np.zeros(2))


def test_verdict_with_torque_limits():
    hand = Hand.salisbury()
    ball = Sphere(center=[0, 0, 0.105], radius=0.03)
    q = hand.grasp_configuration(ball)
    grasp = hand.grasp(q, ball, mu=0.8, torsion=0.004, f_nom=1.0, f_crush=15.0, beta=0.02)
    plan = plan_forces(grasp, [0, 0, -0.981, 0, 0, 0], hand=hand, q=q)
    assert plan.is_held(hand.torque_limits)
    tight = np.abs(plan.joint_torques).max() * 0.5
    reasons = verdict(plan, torque_limits=np.full(hand.nv, tight), joint_names=hand.dof_names).reasons
    assert reasons and all("joint" in r and "N*m" in r for r in reasons)
    assert len(reasons) == int(np.sum(np.abs(plan.joint_torques) > tight))


def test_min_normal_on_its_slip_boundary_is_held_and_flagged(capsys):
    """min_normal puts the Allegro demo's contacts on their slip limits, where rounding decides whether a
    margin lands at -2e-13 N or +2e-13 N.  Both sides are the slip boundary: every level holds, its
    contacts within LIMIT_TOL of the limit are flagged in the JSON, the text and the library alike, eps
    is finite everywhere (no inf, no rounding-sized margin's 1e11), and text, JSON, exit status and
    is_held agree level by level."""
    path = demo_scene_path("allegro")
    status = main(["plan", str(path), "--objective", "min_normal", "--json"])
    text = capsys.readouterr().out
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert status == 0 and data["held"] and data["verdict"].startswith("HELD")
    scene = load_scene(path)
    bound = max(c.alpha * c.f_crush + c.beta / LIMIT_TOL for c in scene.grasp.contacts)
    for r in data["results"]:  # each level's flags are the library's verdict of that plan
        plan = plan_forces(scene.grasp, scene.wrench + r["amplitude"] * scene.sweep_wrench, "min_normal",
                           hand=scene.hand, q=scene.q)
        v = verdict(plan, torque_limits=scene.hand.torque_limits, names=scene.names)
        assert r["held"] == plan.is_held(scene.hand.torque_limits) == v.held is True
        flags = [c["on_slip_boundary"] for c in r["contacts"]]
        assert flags == (np.abs(plan.margins) <= LIMIT_TOL).tolist() and any(flags)
        assert r["on_slip_boundary"] == [scene.names[i] for i, f in enumerate(flags) if f] == list(v.on_slip_boundary)
        assert all(c["epsilon"] is not None and c["epsilon"] <= bound for c in r["contacts"])
    assert main(["plan", str(path), "--objective", "min_normal"]) == status
    out = capsys.readouterr().out
    assert "verdict: HELD" in out and "on their slip boundary" in out and "  boundary" in out
    table = out.split("eps = ")[0]
    assert " inf " not in table and " inf\n" not in table


# --------------------------------------------------------------------------- errors, bench


def test_internal_errors_are_one_line_with_status_4(monkeypatch, capsys):
    def broken(args):
        raise TypeError("something the code did not expect")

    monkeypatch.setitem(cli.COMMANDS, "demo", (*cli.COMMANDS["demo"][:2], broken))
    assert main(["demo"]) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error: TypeError" in err and "Traceback" not in err


def test_compile_reports_every_step_and_a_second_run_loads_from_the_cache():
    """graspopt compile --json: exit 0, every step of compile_kernels reported with its seconds, a progress
    line each on stderr; a second run in the same environment finds every kernel in numba's cache (no
    compile event in any step), whether or not the first compiled."""
    from importlib.util import find_spec

    from graspopt.compile import STEPS

    runs = [subprocess.run([sys.executable, "-m", "graspopt", "compile", "--json"], capture_output=True, text=True,
                           check=False, timeout=900) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr[-2000:]
        result = json.loads(run.stdout)
        assert [s["name"] for s in result["steps"]] == [name for name, _, _ in STEPS]
        assert all(s["seconds"] >= 0 and (s["skipped"] is None) == (requires is None or find_spec(requires) is not None)
                   for s, (_, _, requires) in zip(result["steps"], STEPS, strict=True))
        progress = [line for line in run.stderr.splitlines() if line.startswith("graspopt compile: ")]
        assert len(progress) == len(STEPS), run.stderr
    second = json.loads(runs[1].stdout)
    assert [(s["name"], s["compiled"], s["functions"]) for s in second["steps"]] == [
        (s["name"], False, 0) for s in second["steps"]]
    assert second["compiled"] is False
    quiet = subprocess.run([sys.executable, "-m", "graspopt", "compile", "--quiet"], capture_output=True, text=True,
                           check=False, timeout=900)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr
    assert quiet.stdout.startswith("graspopt compile: ") and "loaded from numba's cache" in quiet.stdout


def test_bench_out_unwritable(tmp_path):
    (tmp_path / "file").write_text("")
    for out in (str(tmp_path / "file" / "sub"), "/proc/nope"):
        r = subprocess.run([sys.executable, "-m", "graspopt", "bench", "--quick", "--out", out],
                           capture_output=True, text=True, check=False, timeout=60)
        assert r.returncode == 3 and "Traceback" not in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1 and "cannot write there" in r.stderr


def test_bench_missed_target_exits_3_naming_the_criterion(tmp_path, monkeypatch, capsys):
    from graspopt import bench
    from graspopt.bench.methods import judge_targets

    def stats(med, p99):
        return {"4": {"median_us": med, "p99_us": p99}}

    names = ["dpp_cvxpy_clarabel", "force_planner_native", "force_planner_native_stage1", "force_planner_clarabel",
             "force_planner_clarabel_stage1", *bench.QP_KEYS]
    speed = {"methods": {n: stats(1000.0, 1200.0) for n in names}, "qp_slip_safe": dict.fromkeys(bench.QP_KEYS,
                                                                                                  True)}
    speed["methods"]["force_planner_clarabel"] = stats(100.0, 10_000.0)  # fast median, slow tail
    targets = judge_targets(speed)  # the real target rules, on made-up timings
    monkeypatch.setattr(bench, "run_benchmark",
                        lambda out, **kw: {"meta": {"wall_s": 1.0}, "targets": targets})
    assert main(["bench", "--out", str(tmp_path)]) == 3
    out, err = capsys.readouterr()
    assert "clarabel " in out and "FAIL (p99 10000 us >= 1000 us)" in out  # the speed-up passed, the tail did not
    assert "FAIL (speed-up 1.00x <" in out
    assert "missed" in err


def test_closed_stdout_ends_quietly():
    proc = subprocess.Popen([sys.executable, "-m", "graspopt", "demo", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.read(1)
    proc.stdout.close()  # the reader goes away (as `| head -1` does)
    err = proc.stderr.read().decode()
    # 3 when the write met the closed pipe; 0 when the whole (small) output was already in the pipe's
    # buffer before the reader left, as with `| head -1` (a race: both are quiet, neither may trace)
    assert proc.wait(timeout=120) in (0, 3) and "Traceback" not in err and "Exception ignored" not in err


# --------------------------------------------------------------------------- plan --capacity


def _strict_json(text: str):
    """json.loads that refuses Infinity / NaN (not JSON)."""
    def refuse(name):
        raise AssertionError(f"non-JSON constant {name} in the output")
    return json.loads(text, parse_constant=refuse)


def test_capacity_load_factor_is_the_scene_wrench_scale(tmp_path, capsys):
    """Alone, --capacity is the largest multiple of the scene wrench that can be held: plan_forces
    holds 0.999 of it and cannot plan 1.001 of it (the planner, not load_capacity, decides)."""
    path = write(tmp_path, SCENE)
    scene = load_scene(path)
    assert main(["plan", str(path), "--capacity", "--json"]) == 0
    data = _strict_json(capsys.readouterr().out)
    s = data["capacity"]
    assert data["mode"] == "load_factor" and data["base_wrench"] == [0.0] * 6
    assert data["direction"] == pytest.approx(scene.wrench.tolist(), rel=1e-15)
    assert data["names"] == ["left", "right", "below"]
    assert plan_forces(scene.grasp, 0.999 * s * scene.wrench).is_held()
    with pytest.raises(graspopt.InfeasibleGraspError):
        plan_forces(scene.grasp, 1.001 * s * scene.wrench)
    assert all(b["name"] in data["names"] for b in data["binding"] if b["contact"] is not None)


def test_capacity_load_factor_below_one_is_not_held(tmp_path, capsys):
    """A load factor below 1: only that fraction of the scene wrench can be held, so the scene is
    NOT HELD (exit 1); it was printed bare with exit 0.  >= 1 says the scene wrench is held."""
    heavy = write(tmp_path, SCENE.replace("mass = 0.2", "mass = 20.0"), "heavy.toml")
    assert main(["plan", str(heavy), "--capacity"]) == 1
    out = capsys.readouterr().out
    s = float(next(x for x in out.splitlines() if x.startswith("capacity:")).split()[1])
    assert 0 < s < 1
    assert (f"meaning: NOT HELD: a load factor below 1: the scene wrench (weight included) cannot be held; "
            f"only {s:.4g} times it can") in out
    assert main(["plan", str(heavy), "--capacity", "--json"]) == 1
    data = _strict_json(capsys.readouterr().out)
    assert data["held"] is False and data["meaning"].startswith("NOT HELD: a load factor below 1")
    assert main(["plan", str(write(tmp_path, SCENE)), "--capacity"]) == 0
    out = capsys.readouterr().out
    assert "meaning: a load factor >= 1: the scene wrench (weight included) is held, and up to" in out


def test_capacity_along_a_direction_text(tmp_path, capsys):
    from test_capacity import bisection_capacity  # the independent reference (world-frame phase one)

    path = write(tmp_path, SCENE)
    scene = load_scene(path)
    assert main(["plan", str(path), "--capacity=-z"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("capacity:"))
    s = float(line.split()[1])
    ref = bisection_capacity(scene.grasp, np.array([0, 0, -1.0, 0, 0, 0]), scene.wrench)
    assert s == pytest.approx(ref, rel=1e-5)  # 6 significant digits printed
    assert "along [0, 0, -1, 0, 0, 0] on top of the scene wrench [0.5, 0, -1.962, 0, 0.01, 0]" in line
    limited = out.split("limited by:\n")[1].split("\n\n")[0].splitlines()
    assert limited and all(x.split()[0] in ("slip", "crush", "f_min", "torque", "geometry") for x in limited)
    assert all("sensitivity" in x and x.split()[1] in ("left", "right", "below") for x in limited)
    assert "f_n [N]" in out and "HELD" not in out and "verdict" not in out
    # the JSON gives the same number, and eps on the limit is null, not Infinity
    assert main(["plan", str(path), "--capacity=0,0,-1,0,0,0", "--json"]) == 0
    data = _strict_json(capsys.readouterr().out)
    assert data["capacity"] == pytest.approx(s, rel=1e-5) and data["mode"] == "direction"


def test_capacity_with_a_hand_names_joints(capsys):
    assert main(["plan", str(demo_scene_path("salisbury")), "--capacity=+mz"]) == 0
    out = capsys.readouterr().out
    assert "joint torques at the limit load" in out and "tau [N*m]" in out
    scene = load_scene(demo_scene_path("salisbury"))
    limited = out.split("limited by:\n")[1].split("\n\n")[0].splitlines()
    torque = [x.split()[1] for x in limited if x.split()[0] == "torque"]
    assert torque and all(name in scene.hand.dof_names for name in torque)


def test_capacity_exit_statuses(tmp_path, capsys):
    path = write(tmp_path, SCENE)
    assert main(["plan", str(path), "--capacity=sideways"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "direction='sideways'" in err
    assert main(["plan", str(path), "--capacity=0,0,0,0,0,0"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    # a zero scene wrench has no load factor
    zero = write(tmp_path, SCENE.replace("mass = 0.2", "mass = 0.0")
                 .replace("force = [0.5, 0.0, 0.0]", "force = [0.0, 0.0, 0.0]")
                 .replace("moment = [0.0, 0.01, 0.0]", "moment = [0.0, 0.0, 0.0]"), "zero.toml")
    assert main(["plan", str(zero), "--capacity"]) == 2
    assert "grows the scene wrench, which is zero" in capsys.readouterr().err
    # the base wrench (20 kg) cannot be held: no capacity, exit 1, one line saying why
    heavy = write(tmp_path, SCENE.replace("mass = 0.2", "mass = 20.0"), "heavy.toml")
    assert main(["plan", str(heavy), "--capacity=+x"]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and "no load capacity (" in captured.err


def test_capacity_escapes_contact_names(tmp_path, capsys):
    """Scene files refuse control characters in names; names reaching run_capacity another way
    (a Scene built in code) are still printed escaped, so they cannot fake a line."""
    scene = load_scene(write(tmp_path, SCENE))
    scene.names = ["left\x1b[2K\rverdict: HELD", "right", "below"]
    assert cli.run_capacity(scene, "", as_json=False, title="t") == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\r" not in out
    assert not any(x.startswith("verdict") for x in out.splitlines())
    assert "left\\x1b[2K\\rverdict: HELD" in out
