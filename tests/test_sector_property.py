"""Property test (hypothesis) of the sector constructor (fuzzy.sector_model): random affine
premises z_k = c_k + a_k' x + b_k theta over random boxes around the equilibrium, and random
matrices affine in z (plus a bilinear z_0 z_1 term: multi-affine), give an EXACT T-S model.

References, all NumPy written here: the premise's exact range over the box (an affine
function's extremes sit at the box's corners: c + sum_i min/max(a_i lo_i, a_i hi_i)), and
the matrices M(z) = M0 + sum_k z_k M_k + z_0 z_1 M_01 at z computed from x and theta; the
package's blended model sum_i h_i M_i must equal them at random points of the region."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st

from tsfm_jax.fuzzy import Premise, SectorSpec, sector_model

KEYS = ("A", "B1", "B2", "C", "D")


@st.composite
def affine_specs(draw):
    n = draw(st.integers(1, 3))
    p = draw(st.integers(1, 2))
    region_states = sorted(draw(st.sets(st.integers(0, n - 1), min_size=1, max_size=n)))
    box = st.tuples(st.floats(-2.0, -0.2), st.floats(0.2, 2.0))
    region = {i: draw(box) for i in region_states}
    with_param = draw(st.booleans())
    params = {}
    if with_param:
        klo = draw(st.floats(0.2, 1.0))
        params["k"] = (klo, klo + draw(st.floats(0.3, 2.0)))
    prem = []
    for _ in range(p):
        a = np.array([draw(st.floats(-2.0, 2.0)) for _ in region_states])
        j = draw(st.integers(0, len(region_states) - 1))  # at least one clear slope: a real range
        a[j] = np.sign(a[j] or 1.0) * max(abs(a[j]), 0.3)
        prem.append((draw(st.floats(-1.0, 1.0)), a, draw(st.floats(-1.0, 1.0)) if with_param else 0.0))
    seed = draw(st.integers(0, 2**31 - 1))
    return n, p, region, params, prem, seed


def _premise_fn(c, a, b, idx):
    idx = np.asarray(idx)

    def fn(x, th):
        z = c + jnp.dot(jnp.asarray(a), x[idx])
        return z + b * th["k"] if "k" in th else z

    return fn


def _numpy_z(prem, idx, x, k):
    """z "N p" of the affine premises at states x "N n" and parameter values k "N"."""
    return np.stack([c + x[:, idx] @ a + b * k for c, a, b in prem], axis=1)


def _exact_range(c, a, b, region, idx, kbox):
    lo = hi = c
    for ai, i in zip(a, idx, strict=True):
        ends = (ai * region[i][0], ai * region[i][1])
        lo, hi = lo + min(ends), hi + max(ends)
    if kbox is not None:
        ends = (b * kbox[0], b * kbox[1])
        lo, hi = lo + min(ends), hi + max(ends)
    return lo, hi


@settings(max_examples=10, deadline=None)
@given(case=affine_specs())
def test_random_affine_premises_give_exact_models(case):
    n, p, region, params, prem, seed = case
    idx = sorted(region)
    rng = np.random.default_rng(seed)
    M0 = {"A": rng.normal(size=(n, n)), "B1": rng.normal(size=(n, 1)), "B2": rng.normal(size=(n, 1)),
          "C": rng.normal(size=(1, n)), "D": rng.normal(size=(1, 1))}
    Mk = [{k: rng.normal(size=v.shape) for k, v in M0.items()} for _ in range(p)]
    M01 = {k: rng.normal(size=v.shape) for k, v in M0.items()} if p == 2 else None

    def mats_jax(z):
        out = {k: jnp.asarray(M0[k]) + sum(z[j] * Mk[j][k] for j in range(p)) for k in KEYS}
        if M01 is not None:
            out = {k: out[k] + z[0] * z[1] * M01[k] for k in KEYS}
        return out

    def mats_numpy(z):  # z "p" -> the reference matrices
        out = {k: M0[k] + sum(z[j] * Mk[j][k] for j in range(p)) for k in KEYS}
        if M01 is not None:
            out = {k: out[k] + z[0] * z[1] * M01[k] for k in KEYS}
        return out

    spec = SectorSpec(premises=tuple(Premise(f"z{j}", _premise_fn(c, a, b, idx)) for j, (c, a, b) in enumerate(prem)),
                      matrices=mats_jax, n=n, region=region, parameters=params, grid=7)
    sm = sector_model(spec)
    assert sm.ts.A.shape == (2**p, n, n)

    # the bounds contain each premise's exact range, and hug it (relative margin only)
    for b_, (c, a, b) in zip(sm.bounds, prem, strict=True):
        lo, hi = _exact_range(c, a, b, region, idx, params.get("k"))
        scale = max(hi - lo, abs(lo), abs(hi))
        assert b_.lo <= lo and b_.hi >= hi, (b_, lo, hi)
        assert b_.lo >= lo - 1e-6 * scale and b_.hi <= hi + 1e-6 * scale, (b_, lo, hi)

    # blended rule matrices == M(z(x, theta)) at random points of the region x parameter box
    N = 64
    x = rng.uniform(-1.0, 1.0, size=(N, n))
    for i, (lo, hi) in region.items():
        x[:, i] = rng.uniform(lo, hi, size=N)
    k = rng.uniform(*params["k"], size=N) if params else np.zeros(N)
    theta = {"k": jnp.asarray(k)} if params else {}
    # one compiled evaluation (eager vmap dispatches op by op: seconds)
    h, inside = jax.jit(jax.vmap(lambda xi, th: (sm.memberships(xi, th), sm.in_region(xi, th))))(
        jnp.asarray(x), theta)
    h = np.asarray(h)
    assert np.all(h >= -1e-15) and np.allclose(h.sum(axis=1), 1.0, rtol=0, atol=1e-13)
    z = _numpy_z(prem, idx, x, k)
    V = {key: np.asarray(getattr(sm.ts, key)) for key in KEYS}
    for t in range(N):
        ref = mats_numpy(z[t])
        for key in KEYS:
            blend = np.einsum("r,rab->ab", h[t], V[key])
            scale = max(1.0, np.max(np.abs(ref[key])))
            np.testing.assert_allclose(blend, ref[key], rtol=0, atol=1e-12 * scale, err_msg=key)
    # and the region flag holds at every one of these points
    assert bool(np.all(np.asarray(inside)))
