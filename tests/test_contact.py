"""Contact and Grasp validation and geometry."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import Contact, Grasp
from graspopt.contact import tangent_frames
from graspopt.grasp import skew

BASE = dict(position=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], mu=0.5, torsion=0.01, f_nom=1.0, f_crush=10.0)


def make(**changes):
    kw = dict(BASE)
    kw.update(changes)
    return Contact(**kw)


def test_normal_is_normalised_and_frame_is_right_handed():
    c = make(normal=[0.0, 3.0, 4.0])
    assert np.allclose(c.normal, [0.0, 0.6, 0.8])
    R = c.frame
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], c.normal)


def test_tangent_frames_follow_the_documented_rule():
    rng = np.random.default_rng(3)
    normals = np.vstack([rng.normal(size=(20, 3)), np.eye(3), -np.eye(3), [[1.0, 1.0, 0.0], [0.0, -2.0, 2.0],
                                                                           [3.0, 3.0, 3.0]]])
    unit, frames = tangent_frames(normals)
    for raw, n, R in zip(normals, unit, frames, strict=True):
        want_n = raw / np.linalg.norm(raw)
        e = np.eye(3)[np.argmin(np.abs(want_n))]  # least-aligned axis, the first one on a tie
        t1 = e - (e @ want_n) * want_n
        t1 /= np.linalg.norm(t1)
        assert np.allclose(n, want_n, atol=1e-15)
        assert np.allclose(R, np.column_stack([t1, np.cross(want_n, t1), want_n]), atol=1e-15)
    assert tangent_frames(np.zeros((0, 3)))[1].shape == (0, 3, 3)


def test_contact_is_immutable():
    c = make()
    with pytest.raises(AttributeError):
        c.mu = 0.7  # type: ignore[misc]
    with pytest.raises(ValueError):
        c.position[0] = 1.0


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(position=[0.0, np.nan, 0.0]), "position"),
        (dict(position=[0.0, 1.0]), "position"),
        (dict(normal=[0.0, 0.0, 0.0]), "normal"),
        (dict(normal=[0.0, np.inf, 1.0]), "normal"),
        (dict(mu=0.0), "mu"),
        (dict(mu=-0.2), "mu"),
        (dict(mu=np.nan), "mu"),
        (dict(torsion=None), "torsion"),
        (dict(torsion=0.0), "torsion"),
        (dict(torsion=-1e-3), "torsion"),
        (dict(f_crush=0.5, f_nom=0.5, f_min=0.5), "f_crush"),
        (dict(f_nom=11.0), "f_nom"),
        (dict(f_nom=0.1, f_min=0.2), "f_nom"),
        (dict(alpha=-1.0), "alpha"),
        (dict(beta=-1.0), "beta"),
        (dict(beta=np.inf), "beta"),
        (dict(alpha=np.nan), "alpha"),
        (dict(alpha=0.0, beta=0.0), "alpha=0 and beta=0"),
        (dict(model="hard"), "model"),
        (dict(f_min=-1.0), "f_min"),
    ],
)
def test_bad_values_name_field_and_value(changes, match):
    with pytest.raises(ValueError, match=match):
        make(**changes)


def test_point_contact_needs_no_torsion():
    c = make(model="point", torsion=None)
    assert c.dim == 3 and not c.is_soft


def test_grip_transform_maps_local_wrenches_to_world():
    rng = np.random.default_rng(1)
    contacts = [make(position=rng.normal(size=3), normal=rng.normal(size=3),
                     model=["soft", "point"][i % 2]) for i in range(4)]
    origin = rng.normal(size=3)
    g = Grasp(contacts, origin=origin)
    c = rng.normal(size=g.n_vars)
    forces, moments = g.world_wrenches(c)
    # independent: sum of forces, and sum of (p - o) x f + m n
    total_f = forces.sum(axis=0)
    total_m = sum(np.cross(k.position - origin, f) + mo for k, f, mo in zip(contacts, forces, moments, strict=True))
    assert np.allclose(g.G @ c, np.concatenate([total_f, total_m]))
    # normal components are the f_n entries
    for k, f, ci in zip(contacts, forces, g.split(c), strict=True):
        assert np.isclose(f @ k.normal, ci[2])
    assert np.allclose(skew([1.0, 2.0, 3.0]) @ [4.0, 5.0, 6.0], np.cross([1, 2, 3], [4, 5, 6]))


def test_null_space_and_particular_solution():
    rng = np.random.default_rng(2)
    g = Grasp([make(position=rng.normal(size=3), normal=rng.normal(size=3)) for _ in range(3)])
    w = rng.normal(size=6)
    cp_ = g.particular_solution(w)
    E = g.internal_forces()
    assert E.shape == (g.n_vars, g.n_vars - 6)
    assert np.allclose(g.G @ cp_, -w)
    assert np.allclose(g.G @ E, 0.0, atol=1e-12)
    assert np.allclose(E.T @ E, np.eye(E.shape[1]))


def test_grasp_rejects_non_contacts():
    with pytest.raises(ValueError, match="contacts\\[0\\]"):
        Grasp([object()])  # type: ignore[list-item]


# ------------------------------------------------------------ extreme input, refused or exact


def test_huge_non_unit_normal_normalises_exactly():
    for scale in (1e160, 1e200, 1e300, 1e-11):
        c = make(normal=[scale, 0.0, 0.0])  # was ZeroDivisionError / a zero normal
        assert np.array_equal(c.normal, [1.0, 0.0, 0.0])
        c = make(normal=[3.0 * scale, 4.0 * scale, 0.0])
        np.testing.assert_allclose(c.normal, [0.6, 0.8, 0.0], rtol=0, atol=2e-16)
        np.testing.assert_allclose(c.frame[:, 2], c.normal, rtol=0, atol=3e-16)
    with pytest.raises(ValueError, match="normal.*non-zero"):  # the documented length rule
        make(normal=[1e-100, 0.0, 0.0])


@pytest.mark.parametrize(("field", "value"), [
    ("mu", 1e155), ("mu", 10**400), ("mu", 1e-13), ("torsion", 1e13), ("f_crush", 1e200),
    ("f_crush", 10**400), ("alpha", 1e154), ("beta", 1e-300), ("f_nom", 5e-324),
])
def test_magnitudes_that_cannot_be_planned_are_refused(field, value):
    params = dict(mu=0.5, f_nom=1.0, f_crush=10.0, torsion=0.005)
    params[field] = value
    with pytest.raises(ValueError, match=field):
        make(**params)


def test_grasp_of_non_sequences_is_refused():
    for bad in (None, 5, "abc", make()):
        with pytest.raises(ValueError, match="contacts"):
            Grasp(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="origin"):
        Grasp([make()], origin=[10**400, 0, 0])


def test_messages_cut_huge_values():
    with pytest.raises(ValueError) as info:
        make(position=list(range(100000)))
    assert len(str(info.value)) < 300


def test_messages_show_plain_numbers_not_numpy_reprs():
    from graspopt._validate import shown

    # was "normal=array([0., 0., 0.])"
    with pytest.raises(ValueError) as info:
        make(normal=np.zeros(3))
    assert str(info.value).startswith("normal=[0.0, 0.0, 0.0]: must be a non-zero vector")
    with pytest.raises(ValueError) as info:
        make(mu=np.float64(-1.0))
    assert "np.float64" not in str(info.value) and "mu=-1.0" in str(info.value)
    assert shown(np.float64(-1.0)) == "-1.0"
    assert shown(np.int64(3)) == "3"
    assert shown([np.float64(0.5), 2]) == "[0.5, 2]"
    assert shown(np.eye(2)) == "[[1.0, 0.0], [0.0, 1.0]]"
    long = shown(np.arange(100000.0).reshape(-1, 2))  # shortened, with its size and shape
    assert long.startswith("[0.0, 1.0, 2.0,") and long.endswith("...] (100000 numbers, shape 50000x2)")
    assert len(long) <= 80
    assert shown(list(range(1000))).endswith(", ...] (1000 items)")
    assert shown(10**5000) == "<an integer of about 5000 digits>"  # its repr raises


def test_wrenches_are_numbers_of_the_right_shape():
    from graspopt.grasp import as_wrench

    for bad in (["1", "2", "3", "4", "5", "6"], np.zeros((2, 3)), [True] * 6, [0, 0, 0, 0, 0, 10**400], "123456"):
        with pytest.raises(ValueError, match="wrench"):
            as_wrench(bad)
    for good in (np.zeros((1, 6)), np.arange(6.0).reshape(6, 1), [0, 0, 0, 0, 0, 2**70]):
        assert as_wrench(good).shape == (6,)


def test_local_vector_inverts_world_wrenches():
    """Grasp.local_vector(world_wrenches(c)) = c, and the world forces rebuild G c independently."""
    rng = np.random.default_rng(7)
    g = Grasp([make(position=rng.normal(size=3), normal=rng.normal(size=3), model=["soft", "point"][i % 2])
               for i in range(5)], origin=rng.normal(size=3))
    c = rng.normal(size=g.n_vars)
    forces, moments = g.world_wrenches(c)
    for contact, f, mo, ci in zip(g.contacts, forces, moments, g.split(c), strict=True):
        assert np.allclose(f, ci[0] * contact.frame[:, 0] + ci[1] * contact.frame[:, 1] + ci[2] * contact.normal)
        assert np.allclose(mo, (ci[3] if contact.is_soft else 0.0) * contact.normal)
    assert np.allclose(g.local_vector(forces, moments), c, atol=1e-14)
    # a moment off the normal is not a contact moment: dropped
    tilted = moments + np.cross(g.normals, rng.normal(size=(5, 3)))
    assert np.allclose(g.local_vector(forces, tilted), c, atol=1e-14)
    with pytest.raises(ValueError, match="forces"):
        g.local_vector(forces[:2], moments)


def test_grasp_numbers_beyond_the_computable_range_are_refused_without_warnings():
    """An origin beyond +-1e12 m (a contact position's range), and forces or contact vectors beyond
    +-1e12 N, are refused naming the field: rotating them overflowed (inf and a RuntimeWarning,
    found by the fuzz tests).  The edges and NaN (NaN in, NaN out) pass."""
    import warnings

    g = Grasp([make(position=[0.05, 0.0, 0.0], normal=[-1.0, 0.0, 0.0]),
               make(position=[-0.05, 0.0, 0.0], normal=[1.0, 1.0, 0.0], model="point")])
    huge = np.zeros((2, 3))
    huge[1] = [0.0, 1.4397569820243256e308, 1.439756982024326e308]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"origin=.*within \+-1e\+12 m"):
            Grasp(g.contacts, origin=[0.0, 1.7e308, 0.0])
        with pytest.raises(ValueError, match=r"forces: entries must be within \+-1e\+12 N; got 1.4"):
            g.local_vector(huge, np.zeros((2, 3)))
        with pytest.raises(ValueError, match=r"moments: entries must be within \+-1e\+12 N\*m"):
            g.local_vector(np.zeros((2, 3)), -huge)
        with pytest.raises(ValueError, match=r"c: entries must be within"):
            g.world_wrenches([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, np.inf])
        far = Grasp(g.contacts, origin=[1e12, 0.0, 0.0]).G
        assert np.isfinite(far).all() and np.abs(far).max() == pytest.approx(1e12)
        assert np.isfinite(g.local_vector(np.full((2, 3), 1e12), np.zeros((2, 3)))).all()
        assert np.isnan(g.world_wrenches([np.nan, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])[0][0]).any()


@pytest.mark.parametrize("field", ["mu", "torsion", "f_nom", "f_crush", "f_min", "alpha", "beta"])
@pytest.mark.parametrize("bad", [np.complex128(0.5), np.True_, np.array(0.5 + 0j)])
def test_numpy_complex_and_bool_scalars_are_refused_by_name(field, bad):
    """np.complex128 was read as its real part (a ComplexWarning) and np.True_ as 1.0."""
    import warnings

    kw = dict(position=(0, 0, 0), normal=(0, 0, 1), mu=0.5, torsion=0.01, f_nom=1.0, f_crush=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=f"^{field}=.*: must be a finite number"):
            Contact(**{**kw, field: bad})
    assert Contact(**{**kw, field: np.array(kw.get(field, 0.5 if field != "f_min" else 0.0))}) is not None  # 0-d real


@pytest.mark.parametrize("bad", [[True, False, False], np.array(["0", "0", "1"]), np.array([0, 0, 1 + 1j])])
def test_vectors_of_other_than_real_numbers_are_refused_by_name(bad):
    with pytest.raises(ValueError, match=r"^normal=.*: must be real numbers, not "):
        Contact(position=(0, 0, 0), normal=bad, mu=0.5, f_nom=1.0, f_crush=10.0, model="point")
    c = Contact(position=(0, 0, 0), normal=(0, 0, 1), mu=0.5, f_nom=1.0, f_crush=10.0, model="point")
    with pytest.raises(ValueError, match=r"^origin=.*: must be real numbers, not "):
        Grasp([c], origin=bad)
