"""Premise bounds are data of the plant (issue 19, "Why" item 1): two plants that differ only
in a fixed field carry their own bounds under jit, under vmap and after other plants were
built; a stale plant never silently uses other bounds. References: the bounds and the
product memberships of the pendulum written out in NumPy (a dense grid that holds the
analytic extremes: theta = 0 and |theta| = theta_max, the mass-box corners)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.fuzzy import Premise, SectorSpec
from tsfm_jax.plants import AbstractPlant, HalfCar, InvertedPendulum, MassSpring, _bounds, as_batch

X = np.array([0.3, 0.0])


def _numpy_memberships(l, x=X, m=2.0, M=8.0, g=9.8, theta_max=0.5):
    """h of the pendulum at x: z1 = g sinc/den, z2 = cos/((m+M) den), bounds over the
    region x mass box on a grid that contains theta = 0, +-theta_max and the box corners."""
    def z(th, mm, MM):
        den = 4 * l / 3 - mm * l * np.cos(th) ** 2 / (mm + MM)
        return g * np.sinc(th / np.pi) / den, np.cos(th) / (mm + MM) / den

    th, mm, MM = np.meshgrid(np.linspace(-theta_max, theta_max, 201), np.linspace(1.5, 2.5, 11),
                             np.linspace(6.0, 10.0, 11), indexing="ij")
    z1g, z2g = z(th, mm, MM)
    lo, hi = np.array([z1g.min(), z2g.min()]), np.array([z1g.max(), z2g.max()])
    zx = np.array(z(x[0], m, M))
    w_hi = (zx - lo) / (hi - lo)
    w = np.stack([1 - w_hi, w_hi], axis=1)  # (premise, lo/hi)
    # default rule order: binary counting, premise 1 the most significant digit
    return np.array([w[0, a] * w[1, b] for a in (0, 1) for b in (0, 1)]), lo


def _jit_h(p, x=X):
    return np.asarray(jax.jit(lambda q, xx: q.memberships(xx))(p, jnp.asarray(x)))


def test_the_issues_numbers_jit_equals_eager():
    """Issue 19: build l = 0.5, then l = 1.0; the first plant's jitted memberships at
    x = (0.3, 0) were (3.38, -7.45, -4.21, 9.28) against the eager (0.343, 0.233, 0.253, 0.171)."""
    a = InvertedPendulum(l=0.5)
    InvertedPendulum(l=1.0).sector_model()
    want, lo = _numpy_memberships(0.5)
    np.testing.assert_allclose(want, [0.343, 0.233, 0.253, 0.171], atol=5e-4)
    np.testing.assert_allclose(_jit_h(a), want, rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.asarray(a.memberships(jnp.asarray(X))), want, rtol=0, atol=1e-8)
    assert a.premise_bounds.bounds[0].lo == pytest.approx(lo[0], rel=1e-8)  # 15.24, not 7.62


def test_two_plants_differing_in_a_fixed_field_keep_their_own_bounds_under_jit_and_vmap():
    a, b = InvertedPendulum(l=0.5), InvertedPendulum(l=1.0)
    # other plants built in between, of the same and of other structures
    InvertedPendulum(l=2.0), HalfCar(), MassSpring(), InvertedPendulum(l=0.7)
    for p, l in ((a, 0.5), (b, 1.0)):
        want, _ = _numpy_memberships(l)
        np.testing.assert_allclose(_jit_h(p), want, rtol=0, atol=1e-8)
        # vmap over a batch of cases of this plant (uncertain m batched, l shared)
        ms = jnp.array([1.6, 2.0, 2.4])
        batch = as_batch(p.with_parameters(m=ms))
        got = jax.vmap(lambda q: q.memberships(jnp.asarray(X)))(batch)
        for i, mi in enumerate(np.asarray(ms)):
            np.testing.assert_allclose(got[i], _numpy_memberships(l, m=float(mi))[0], rtol=0, atol=1e-8)
        # in_region under jit agrees with the NumPy bounds: x = (0.3, 0) inside, 0.6 outside
        assert bool(jax.jit(lambda q: q.in_region(jnp.asarray(X)))(p))
        assert not bool(jax.jit(lambda q: q.in_region(jnp.array([0.6, 0.0])))(p))
    assert a.premise_bounds != b.premise_bounds


def test_with_parameters_of_a_fixed_field_recomputes_the_bounds():
    b = InvertedPendulum().with_parameters(l=1.0)
    assert b.premise_bounds == InvertedPendulum(l=1.0).premise_bounds
    np.testing.assert_allclose(_jit_h(b), _numpy_memberships(1.0)[0], rtol=0, atol=1e-8)
    # a field the premises do not read keeps the record (nothing to recompute)
    a = InvertedPendulum()
    assert a.with_parameters(gust=0.5).premise_bounds is a.premise_bounds


def test_a_stale_plant_recomputes_eagerly_and_raises_under_jit():
    a = InvertedPendulum(l=0.5)
    stale = eqx.tree_at(lambda p: p.l, a, 1.0)  # bypasses the constructor: record of l = 0.5
    np.testing.assert_allclose(np.asarray(stale.memberships(jnp.asarray(X))), _numpy_memberships(1.0)[0],
                               rtol=0, atol=1e-8)
    with pytest.raises(Exception, match=r"premise bounds were computed for l=0.5"):
        _jit_h(stale)
    # a batch over l: one record cannot serve both values
    batch = eqx.tree_at(lambda p: p.l, as_batch(a, 2), jnp.array([0.5, 1.0]))
    with pytest.raises(Exception, match=r"premise bounds were computed for l=0.5"):
        jax.block_until_ready(jax.vmap(lambda q: q.memberships(jnp.asarray(X)))(batch))
    with pytest.raises(ValueError, match=r"field 'l' is batched with different values"):
        batch.sector_model()


def test_the_record_names_only_the_fields_the_bounds_depend_on():
    """The half-car premises read only the masses (uncertain): batching a stiffness needs no
    check, and the batch gets the unbatched memberships."""
    assert [p for p, _, _ in InvertedPendulum().premise_bounds.computed_for] == [".l", ".g"]
    hc = HalfCar()
    assert hc.premise_bounds.computed_for == ()
    assert MassSpring().premise_bounds.computed_for == ()
    batch = eqx.tree_at(lambda p: p.ksf, as_batch(hc, 3), jnp.array([16000.0, 18000.0, 20000.0]))
    got = jax.jit(jax.vmap(lambda q: q.memberships()))(batch)
    np.testing.assert_allclose(got, np.broadcast_to(np.asarray(hc.memberships()), (3, 8)), rtol=0, atol=1e-15)


class _Cubic(AbstractPlant):
    """x0'' = -c k x0^3 + u, premise z = k x0^2 on |x0| <= 1: bounds (0, k); k has no
    default (a field declared after the base class's defaulted one)."""

    k: float
    c: float = 1.0

    def vector_field(self, t, x, u):
        return jnp.stack([x[1], -self.c * self.k * x[0] ** 3 + u[0]])

    def disturbance(self, t, x):
        return jnp.zeros(1)

    def actuator_term(self, x):
        return jnp.zeros(1)

    def outputs(self, x, u):
        return jnp.stack([x[0], u[0]])

    def initial_state(self):
        return jnp.zeros(2)

    def sector(self):
        zero = jnp.zeros(())
        return SectorSpec(
            premises=(Premise("k x0^2", lambda x, th: self.k * x[0] ** 2),),
            matrices=lambda z: {"A": jnp.array([[zero, zero + 1.0], [-self.c * z[0], zero]]),
                                "B1": jnp.array([[0.0], [1.0]]), "B2": jnp.array([[0.0], [1.0]]),
                                "C": jnp.array([[1.0, 0.0], [0.0, 0.0]]), "D": jnp.array([[0.0], [1.0]])},
            n=2, region={0: (-1.0, 1.0)})


def test_a_user_plant_with_a_field_without_default_gets_its_own_bounds():
    p, q = _Cubic(2.0), _Cubic(k=3.0)
    for pl, k in ((p, 2.0), (q, 3.0)):
        (b,) = pl.premise_bounds.bounds
        assert (b.lo, b.hi) == pytest.approx((0.0, k), abs=1e-8)
        assert [c for c, _, _ in pl.premise_bounds.computed_for] == [".k"]
        # h = ((hi - z) / (hi - lo), (z - lo) / (hi - lo)) at z = k / 4
        h = np.asarray(jax.jit(lambda a: a.memberships(jnp.array([0.5, 0.0])))(pl))
        np.testing.assert_allclose(h, [0.75, 0.25], atol=1e-8)
    # c does not reach the premises: changing it keeps the record
    assert eqx.tree_at(lambda a: a.c, p, 2.0).premise_bounds is p.premise_bounds
    assert bool(jax.jit(lambda a: a.in_region(jnp.array([0.5, 0.0])))(eqx.tree_at(lambda a: a.c, p, 2.0)))


def test_the_memo_is_keyed_by_content_not_structure():
    _bounds._MEMO.clear()
    a, b = InvertedPendulum(l=0.5), InvertedPendulum(l=1.0)
    assert len(_bounds._MEMO) == 2 and a.premise_bounds != b.premise_bounds
    assert InvertedPendulum(l=0.5).premise_bounds is a.premise_bounds  # identical content: memo hit


def test_the_disk_cache_is_keyed_by_code_and_values_and_checked_on_load(tmp_path, monkeypatch):
    import json

    import tsfm_jax.plants._bounds as B

    monkeypatch.setenv("TSFM_JAX_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("TSFM_JAX_NO_CACHE", raising=False)
    B._MEMO.clear()
    a = InvertedPendulum(l=0.45)
    files = list((tmp_path / "premise_bounds").glob("*.json"))
    assert len(files) == 1
    calls = []
    real = B.premise_bounds_of
    monkeypatch.setattr(B, "premise_bounds_of", lambda spec: calls.append(1) or real(spec))
    B._MEMO.clear()
    assert InvertedPendulum(l=0.45).premise_bounds == a.premise_bounds and calls == []  # loaded, not computed
    # another value of a field: another file
    B._MEMO.clear()
    InvertedPendulum(l=0.46)
    assert len(list((tmp_path / "premise_bounds").glob("*.json"))) == 2 and len(calls) == 1
    # a file whose probe values do not match the premises is not trusted: recomputed, rewritten
    data = json.loads(files[0].read_text())
    data["probes"]["z"][0][0] += 1e-6
    files[0].write_text(json.dumps(data))
    B._MEMO.clear()
    assert InvertedPendulum(l=0.45).premise_bounds == a.premise_bounds and len(calls) == 2
    # bounds edited in the file (probes inside them still): the record is recomputed
    data = json.loads(files[0].read_text())
    data["bounds"][0]["lo"] = data["bounds"][0]["grid_lo"] + 1.0
    files[0].write_text(json.dumps(data))
    B._MEMO.clear()
    assert InvertedPendulum(l=0.45).premise_bounds == a.premise_bounds and len(calls) == 3
    # the same class name, module and values, other code (x0^3 written as a product): another key
    class Twin(_Cubic):
        pass

    class Other(_Cubic):
        def vector_field(self, t, x, u):
            return jnp.stack([x[1], -self.c * self.k * x[0] * x[0] * x[0] + u[0]])

    Other.__qualname__ = Twin.__qualname__
    keys = [B._disk_key(p, p._complete(p.sector()), B._memo_key(p)) for p in (Twin(2.0), Other(2.0))]
    assert keys[0] is not None and keys[0] != keys[1]
    monkeypatch.setenv("TSFM_JAX_NO_CACHE", "1")
    assert B.cache_dir() is None
