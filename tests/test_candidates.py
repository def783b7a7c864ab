"""graspopt.candidates (graspopt.sampling): every candidate is a grasp, the sampling is seeded, bad input refused."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import graspopt
from graspopt.robot import Box, Cylinder, Hand, Sphere
from graspopt.sampling import CandidateSet, candidates

PARAMS = {"mu": 0.8, "torsion": 0.005, "f_nom": 1.0, "f_crush": 15.0, "beta": 0.02}
TOL = 1e-6  # the IK's tolerance (candidates' default)


@pytest.fixture(scope="module")
def hands() -> dict[str, Hand]:
    return {"salisbury": Hand.salisbury(), "allegro": Hand.allegro()}


#: objects the pre-shapes surround: the Salisbury hand's above its palm (+z), the Allegro's in front of it (+x)
OBJECTS = {
    "salisbury": {
        "sphere": Sphere([0.0, 0.0, 0.105], 0.03),
        "cylinder": Cylinder([0.0, 0.0, 0.10], [0, 1, 0], 0.02, 0.08),
        "box": Box([0.0, 0.0, 0.10], np.eye(3), [0.04, 0.06, 0.04]),
    },
    "allegro": {
        "sphere": Sphere([0.10, 0.01, 0.03], 0.035),
        "cylinder": Cylinder([0.10, 0.01, 0.03], [0, 0, 1], 0.03, 0.12),
        "box": Box([0.10, 0.01, 0.03], np.eye(3), [0.05, 0.05, 0.10]),
    },
}
CASES = [(h, o) for h in OBJECTS for o in OBJECTS[h]]


def assert_real_grasps(hand: Hand, cs: CandidateSet, params: dict[str, float]) -> None:
    """Each candidate checked from q alone: forward kinematics, the shape's own queries, the joint limits."""
    k = hand.n_fingers
    assert cs.q.shape == (cs.n_ok, hand.nq)
    assert cs.positions.shape == cs.normals.shape == (cs.n_ok, k, 3)
    assert cs.origins.shape == (cs.n_ok, 3) and cs.wrench.shape == (cs.n_ok, 6)
    for i in range(cs.n_ok):
        obj = cs.object_at(i)
        q = cs.q[i]
        assert np.all(q >= hand.lower) and np.all(q <= hand.upper)
        centres = np.array([pl.translation for pl in hand.fingertip_placements(q)])  # forward kinematics
        for f in range(k):
            p, n = cs.positions[i, f], cs.normals[i, f]
            r = hand.fingertip_radii[f]
            assert abs(obj.signed_distance(p)) <= TOL  # on the surface
            assert abs(obj.signed_distance(centres[f]) - r) <= TOL  # the fingertip sphere touches it
            np.testing.assert_allclose(np.linalg.norm(n), 1.0, atol=1e-12)
            np.testing.assert_allclose(n, -obj.normal(centres[f]), atol=1e-9)  # inward, at the fingertip
            np.testing.assert_allclose(p, centres[f] + r * n, atol=2 * TOL)  # the touching point of the sphere
        np.testing.assert_allclose(cs.origins[i], obj.center, atol=0)
        g = hand.grasp(q, obj, tol=TOL, **params)  # what the hand itself says the grasp is
        np.testing.assert_allclose(cs.positions[i], g.positions, atol=1e-12)
        np.testing.assert_allclose(cs.normals[i], g.normals, atol=1e-12)
        gi = cs.grasp(i)
        np.testing.assert_allclose(gi.positions, g.positions, atol=1e-12)
        fields = ("mu", "f_nom", "f_crush", "torsion", "f_min", "alpha", "beta", "model", "active", "name")
        assert [[getattr(c, f) for f in fields] for c in gi.contacts] == \
            [[getattr(c, f) for f in fields] for c in g.contacts]


@pytest.mark.parametrize("which, shape", CASES)
def test_every_candidate_is_a_grasp(hands, which, shape):
    hand, obj = hands[which], OBJECTS[which][shape]
    n = 12 if which == "allegro" else 16
    cs = candidates(hand, obj, n, seed=7, **PARAMS)
    assert cs.n_ok + cs.n_failed == cs.n_requested == n
    assert sum(cs.failures.values()) == cs.n_failed
    assert cs.n_ok >= n // 2, cs.failures  # the pre-shapes surround the object: most converge
    assert cs.hand == hand.name and cs.object is obj
    assert len(set(cs.sample.tolist())) == cs.n_ok and np.all(np.diff(cs.sample) > 0)
    assert np.all(cs.iterations <= 50)
    assert_real_grasps(hand, cs, PARAMS)
    np.testing.assert_allclose(cs.wrench, np.tile([0, 0, -0.1 * 9.81, 0, 0, 0], (cs.n_ok, 1)), atol=1e-15)
    # the candidates differ (the pre-shapes do)
    assert np.ptp(cs.positions, axis=0).max() > 1e-3
    assert cs.ik_seconds > 0.0 and cs.seconds_per_sample > 0.0


@pytest.mark.parametrize("which", ["salisbury", "allegro"])
def test_moved_and_turned_objects(hands, which):
    hand, obj = hands[which], OBJECTS[which]["box"]
    cs = candidates(hand, obj, 10, seed=3, object_shift=0.005, object_tilt=0.3, mass=0.25, **PARAMS)
    assert cs.n_ok >= 5, cs.failures
    assert_real_grasps(hand, cs, PARAMS)
    moved = np.abs(cs.origins - obj.center)
    assert moved.max() <= 0.005 and moved.max() > 0.0
    for i in range(cs.n_ok):
        R = cs.rotations[i]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
        assert angle <= 0.3 + 1e-12
        np.testing.assert_allclose(cs.object_at(i).rotation, R @ obj.rotation, atol=1e-15)
    np.testing.assert_allclose(cs.wrench[:, 2], -0.25 * 9.81)


def test_seeded(hands):
    hand, obj = hands["salisbury"], OBJECTS["salisbury"]["cylinder"]
    a = candidates(hand, obj, 8, 11, **PARAMS)
    b = candidates(hand, obj, 8, np.random.default_rng(11), **PARAMS)
    c = candidates(hand, obj, 8, 12, **PARAMS)
    for name in ("q", "positions", "normals", "origins", "sample"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.n_ok == c.n_ok == 8 and not np.allclose(a.q, c.q)
    # a Generator is advanced: two calls on one stream differ
    rng = np.random.default_rng(11)
    first, second = candidates(hand, obj, 4, rng, **PARAMS), candidates(hand, obj, 4, rng, **PARAMS)
    assert not np.allclose(first.q, second.q)


def test_failures_are_counted_not_raised(hands):
    hand = hands["salisbury"]
    far = Sphere([0.0, 0.0, 1.0], 0.03)  # out of reach
    cs = candidates(hand, far, 5, 0, max_iter=5, **PARAMS)
    assert cs.n_ok == 0 and cs.n_failed == 5 and sum(cs.failures.values()) == 5
    assert all(reason.endswith(": gap") for reason in cs.failures)
    assert cs.q.shape == (0, hand.nq) and cs.positions.shape == (0, 3, 3) and cs.wrench.shape == (0, 6)
    # a mix: the same object, some pre-shapes too wild for a few iterations
    mix = candidates(hand, OBJECTS["salisbury"]["sphere"], 12, 1, joint_spread=1.5, max_iter=3, **PARAMS)
    assert mix.n_ok + mix.n_failed == 12 and sum(mix.failures.values()) == mix.n_failed
    assert_real_grasps(hand, mix, PARAMS)


def test_bad_inputs_are_refused_by_name(hands):
    hand, obj = hands["salisbury"], OBJECTS["salisbury"]["sphere"]
    cases = [
        ({"n": 0}, "n=0"), ({"n": True}, "n=True"), ({"n": 2.0}, "n=2.0"), ({"n": "3"}, "n="),
        ({"seed": None}, "seed=None"), ({"seed": True}, "seed=True"), ({"seed": 1.5}, "seed=1.5"),
        ({"seed": -1}, "seed=-1"), ({"obj": "box"}, "obj="), ({"obj": None}, "obj=None"),
        ({"hand": "allegro"}, "hand="), ({"mass": 0.0}, "mass=0"), ({"mass": float("nan")}, "mass=nan"),
        ({"joint_spread": -0.1}, "joint_spread=-0.1"), ({"object_shift": -1}, "object_shift=-1"),
        ({"object_tilt": 4.0}, "object_tilt=4"), ({"max_iter": 0}, "max_iter=0"), ({"max_iter": 2.5}, "max_iter"),
        ({"progress": "yes"}, "progress="), ({"tol": 0.0}, "tol=0"), ({"mu": -1.0}, "mu="),
    ]
    for change, words in cases:
        args = {"hand": hand, "obj": obj, "n": 2, "seed": 0, **PARAMS, **change}
        with pytest.raises(ValueError, match=words.replace("(", r"\(")):
            candidates(**args)
    with pytest.raises(ValueError, match="f_nom"):  # a missing contact parameter, before any sampling
        candidates(hand, obj, 2, 0, mu=0.8, torsion=0.005, f_crush=15.0)
    cs = candidates(hand, obj, 2, 0, **PARAMS)
    for i in (2, -3, True, 0.5):
        with pytest.raises(ValueError, match="i="):
            cs.grasp(i)  # type: ignore[arg-type]


def test_object_motion_needs_a_primitive(hands):
    class Ball:  # a Shape that is not one of the primitives
        center = np.array([0.0, 0.0, 0.105])

        def project(self, point):
            return Sphere(self.center, 0.03).project(point)

    hand = hands["salisbury"]
    cs = candidates(hand, Ball(), 3, 0, **PARAMS)  # any Shape, kept where it is
    assert cs.n_ok == 3
    with pytest.raises(ValueError, match="object_shift and object_tilt need"):
        candidates(hand, Ball(), 3, 0, object_shift=0.01, **PARAMS)


def test_top_level_name_is_the_function():
    code = ("import graspopt.sampling, graspopt\n"
            "assert graspopt.candidates is graspopt.sampling.candidates\n"
            "h = graspopt.Hand.salisbury()\n"
            "cs = graspopt.candidates(h, graspopt.Sphere([0, 0, 0.105], 0.03), 2, 0, mu=0.8, torsion=0.005,"
            " f_nom=1.0, f_crush=15.0)\n"
            "assert isinstance(cs, graspopt.CandidateSet) and cs.n_ok == 2\n")
    subprocess.run([sys.executable, "-c", code], check=True)
    assert graspopt.CandidateSet is CandidateSet


def test_progress_bar(hands, capsys):
    cs = candidates(hands["salisbury"], OBJECTS["salisbury"]["sphere"], 3, 0, progress=True, **PARAMS)
    assert cs.n_ok == 3
    assert "candidates salisbury_hand" in capsys.readouterr().err


def test_to_dataset(hands, tmp_path):
    dataset = pytest.importorskip("graspopt.dataset")
    hand, obj = hands["allegro"], OBJECTS["allegro"]["box"]
    cs = candidates(hand, obj, 6, 5, **PARAMS)
    ds = cs.to_dataset(tmp_path / "ds")
    back = dataset.read_dataset(tmp_path / "ds")
    assert back.n_rows == ds.n_rows == cs.n_ok
    rows = [back.read_partition(p) for p in back.partitions()]
    np.testing.assert_array_equal(np.concatenate([r.grasp_id for r in rows]), cs.sample)
    np.testing.assert_allclose(np.concatenate([r.positions for r in rows]), cs.positions)
    np.testing.assert_allclose(np.concatenate([r.normals for r in rows]), cs.normals)
    np.testing.assert_allclose(np.concatenate([r.wrenches for r in rows]), cs.wrench)
    np.testing.assert_allclose(np.concatenate([r.origins for r in rows]), cs.origins)
    np.testing.assert_allclose(np.array([q for r in rows for q in r.q]), cs.q)
    assert list(back.layouts) == [0] and back.layouts[0].contacts[0].mu == 0.8


def test_to_dataset_call_follows_the_spec(hands, monkeypatch, tmp_path):
    """The call to write_dataset as DATASET_SPEC.md fixes it (a stand-in module records it)."""
    import types

    calls = []

    def write_dataset(path, layouts, *, layout_ids, positions, normals, wrenches, origins=None, grasp_ids=None,
                      hand=None, q=None, rows_per_group=50_000, overwrite=False):
        calls.append(locals())
        return "written"

    monkeypatch.setitem(sys.modules, "graspopt.dataset", types.SimpleNamespace(write_dataset=write_dataset))
    cs = candidates(hands["salisbury"], OBJECTS["salisbury"]["box"], 4, 0, **PARAMS)
    assert cs.to_dataset(tmp_path / "ds", overwrite=True, rows_per_group=2) == "written"
    (call,) = calls
    assert call["layouts"] == {0: cs.template} and call["overwrite"] and call["rows_per_group"] == 2
    assert call["layout_ids"].shape == (4,) and np.all(call["layout_ids"] == 0)
    assert call["positions"] is cs.positions and call["normals"] is cs.normals and call["q"] is cs.q
    assert call["wrenches"] is cs.wrench and call["origins"] is cs.origins
    np.testing.assert_array_equal(call["grasp_ids"], cs.sample)
    assert call["hand"] == "salisbury_hand"
