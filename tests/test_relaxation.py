"""The relaxation records (core/relaxation.py) against independent statements: the Polya
identity (sum_k h_k)^d Phi(h) = sum_alpha h^alpha C_alpha, counts, soundness on the
simplex, monotonicity in the degree, and the Lyapunov class records."""

import itertools
import math

import numpy as np
import pytest

from tsfm_jax.core.lyapunov import (
    Common,
    MembershipDependent,
    ParameterDependent,
    lyapunov_from_dict,
    lyapunov_from_name,
)
from tsfm_jax.core.relaxation import (
    EveryPair,
    Polya,
    Tanaka,
    Tuan,
    relaxation_from_dict,
    relaxation_from_name,
)

RELAXATIONS = [EveryPair(), Tanaka(), Tuan(), Polya(degree=1), Polya(degree=2), Polya(degree=3)]


def _blocks(rng, r, q, size=2):
    out = {}
    for idx in itertools.product(range(r), repeat=q):
        M = rng.normal(size=(size, size))
        out[idx] = M + M.T
    return out


def _poly(blocks, h):
    return sum(np.prod(h[list(idx)]) * P for idx, P in blocks.items())


def _poly_grid(blocks, H):
    """Phi(h) for every row h of H, stacked."""
    idx = list(blocks)
    weights = np.stack([np.prod(H[:, list(k)], axis=1) for k in idx], 1)
    return np.einsum("hk,kab->hab", weights, np.stack([blocks[k] for k in idx]))


def _combo(cond, blocks):
    return sum(w * blocks[idx] for idx, w in cond.terms)


@pytest.mark.parametrize("r,q,d", [(2, 2, 0), (3, 2, 1), (3, 2, 2), (2, 3, 2), (4, 2, 3), (3, 1, 2)])
def test_polya_identity(r, q, d):
    """sum_alpha h^alpha scale_alpha sum_t w_t Phi_t == (sum h)^d Phi(h) for unnormalized h
    (a wrong multinomial coefficient or weight breaks it)."""
    rng = np.random.default_rng(r * 100 + q * 10 + d)
    blocks = _blocks(rng, r, q)
    conds = Polya(degree=d).conditions(r, q)
    assert len(conds) == math.comb(r + d + q - 1, d + q)
    for _ in range(5):
        h = rng.uniform(0.1, 2.0, size=r)
        lhs = sum(np.prod(h ** np.array(c.monomial)) * c.scale * _combo(c, blocks) for c in conds)
        np.testing.assert_allclose(lhs, h.sum() ** d * _poly(blocks, h), rtol=1e-12, atol=1e-12)
    for c in conds:
        assert sum(c.monomial) == d + q
        assert abs(sum(w for _, w in c.terms) - 1.0) < 1e-14 and all(w > 0 for _, w in c.terms)


def test_tanaka_is_polya_zero():
    for r in (1, 2, 4):
        assert Tanaka().conditions(r) == Polya(degree=0).conditions(r)
    # q = 2: Phi_ii and (Phi_ij + Phi_ji) / 2
    c = Tanaka().conditions(2)
    assert [sorted(t for t in x.terms) for x in c] == [[((0, 0), 1.0)], [((0, 1), 0.5), ((1, 0), 0.5)],
                                                       [((1, 1), 1.0)]]


def test_counts():
    for r in (1, 2, 3, 5):
        assert EveryPair().n_conditions(r) == r * r and EveryPair().n_conditions(r, 3) == r ** 3
        assert Tanaka().n_conditions(r) == r * (r + 1) // 2
        assert Tuan().n_conditions(r) == r * r
        assert Tuan().n_conditions(r, 3) == r ** 3
        assert Polya(degree=2).n_conditions(r) == math.comb(r + 3, 4)


def _holds(rel, blocks, r, q):
    return all(np.linalg.eigvalsh(_combo(c, blocks)).max() < 0 for c in rel.conditions(r, q))


def _simplex(r, n=40):
    if r == 2:
        t = np.linspace(0, 1, n + 1)
        return np.stack([t, 1 - t], 1)
    return np.random.default_rng(0).dirichlet(np.ones(r), size=500)


@pytest.mark.parametrize("r,q", [(2, 2), (3, 2), (2, 3)])
def test_sound_and_monotone(r, q):
    """Whenever a relaxation's LMIs hold, Phi(h) < 0 on the simplex; Polya(d + 1) holds
    whenever Polya(d) does; Tanaka holds whenever EveryPair does; and on random block
    sets near the boundary each weaker relaxation accepts some that the stronger refuses."""
    rng = np.random.default_rng(7 + r + q)
    H = _simplex(r)
    accepted = {str(rel): 0 for rel in RELAXATIONS}
    for _ in range(300):
        blocks = _blocks(rng, r, q, size=2)
        shift = rng.uniform(0.0, 4.0)
        blocks = {k: v - shift * np.eye(2) for k, v in blocks.items()}
        ok = {str(rel): _holds(rel, blocks, r, q) for rel in RELAXATIONS}
        for rel in RELAXATIONS:
            if ok[str(rel)]:
                accepted[str(rel)] += 1
                worst = np.linalg.eigvalsh(_poly_grid(blocks, H)).max()
                assert worst < 1e-12, (rel, worst)
        assert not ok["EveryPair()"] or ok["Tanaka()"]
        for d in (1, 2):
            assert not ok[str(Polya(degree=d))] or ok[str(Polya(degree=d + 1))]
        assert not ok["Tanaka()"] or ok[str(Polya(degree=1))]
    assert accepted["Tanaka()"] > accepted["EveryPair()"]
    assert accepted[str(Polya(degree=3))] >= accepted[str(Polya(degree=1))] > accepted["Tanaka()"]
    if q == 2:
        assert accepted["Tuan()"] > accepted["EveryPair()"]


def test_tuan_two_rules_boundary():
    """r = 2, scalars: Phi_11 = Phi_22 = -1, Phi_12 + Phi_21 = s. Phi(1/2, 1/2) = (s - 2)/4:
    Tuan (-2 + s < 0) is exact here; Tanaka (s < 0) refuses 0 < s < 2."""
    for s, tuan, tanaka in ((1.9, True, False), (2.1, False, False), (-0.1, True, True)):
        blocks = {(0, 0): np.array([[-1.0]]), (1, 1): np.array([[-1.0]]),
                  (0, 1): np.array([[s / 2]]), (1, 0): np.array([[s / 2]])}
        assert _holds(Tuan(), blocks, 2, 2) is tuan
        assert _holds(Tanaka(), blocks, 2, 2) is tanaka


def test_names_and_documents():
    for rel in RELAXATIONS:
        assert relaxation_from_dict(rel.to_dict()) == rel
    assert relaxation_from_name("polya:2") == Polya(degree=2)
    assert relaxation_from_name("Tanaka") == Tanaka()
    assert relaxation_from_name("every-pair") == EveryPair()
    assert relaxation_from_dict(None) == EveryPair()
    for bad in ("polya:-1", "polya:x", "tuan:2", "lmi"):
        with pytest.raises(ValueError, match="relaxation"):
            relaxation_from_name(bad)
    with pytest.raises(ValueError, match="degree"):
        Polya(degree=-1)
    with pytest.raises(ValueError, match="degree"):
        Polya(degree=1.5)
    for ly in (Common(), ParameterDependent(), MembershipDependent(), MembershipDependent(rate_bounds=(1.0, 2.0))):
        assert lyapunov_from_dict(ly.to_dict()) == ly
    assert lyapunov_from_name("parameter") == ParameterDependent()
    with pytest.raises(ValueError, match="lyapunov"):
        lyapunov_from_name("fuzzy")
    with pytest.raises(ValueError, match="rate_bounds"):
        MembershipDependent(rate_bounds=(-1.0,))
