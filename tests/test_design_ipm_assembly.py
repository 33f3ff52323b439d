"""The assembly of the design SDP for the IPM: the dilated block eq. (33) as cvxpy builds it
(synthesis/lmi.py `dilated_expr`, the compact selector form) against the nine-block
reference form (`_dilated_expr_bmat`) and the NumPy matrix (`dilated_num`), and the
conic data cvxpy hands the solver from each form on Example 2."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from tsfm_jax.plants import HalfCar
from tsfm_jax.synthesis import DesignProblem, lmi
from tsfm_jax.synthesis._ipm import SOLVER


@pytest.mark.parametrize("seed", [0, 1])
def test_dilated_expr_equals_the_block_form_and_the_numpy_matrix(seed):
    rng = np.random.default_rng(seed)
    n, m, q = 4, 2, 3
    A, B1 = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    C, D = rng.standard_normal((q, n)), rng.standard_normal((q, m))
    G, Y = cp.Variable((n, n)), cp.Variable((m, n))
    X, g = cp.Variable((n, n), symmetric=True), cp.Variable()
    G.value, Y.value = rng.standard_normal((n, n)), rng.standard_normal((m, n))
    Xv = rng.standard_normal((n, n))
    X.value, g.value = Xv + Xv.T, 1.7
    new = lmi.dilated_expr(A, B1, C, D, G, Y, X, g).value
    ref = lmi._dilated_expr_bmat(A, B1, C, D, G, Y, X, g).value
    np.testing.assert_allclose(new, ref, rtol=1e-14, atol=1e-13)
    # its symmetric part is eq. (33) itself
    num = lmi.dilated_num(A, B1, C, D, G.value, Y.value, X.value, g.value)
    np.testing.assert_allclose(0.5 * (new + new.T), num, rtol=1e-13, atol=1e-12)


def _data(problem: DesignProblem) -> dict:
    problem.set_lam(-30.0)
    data, _, _ = problem.problem.get_problem_data(SOLVER)
    return data


def test_example2_conic_data_are_those_of_the_block_form(monkeypatch):
    """Example 2 (the plant's design_spec: structured gains, G_j and Y_j affine in the
    parameter lam): cvxpy's A, b, c and cone sizes from the compact form equal those from
    the nine-block form, so the solver sees the same problem."""
    hc = HalfCar()
    spec = hc.design_spec()
    new = _data(DesignProblem(hc, spec))
    monkeypatch.setattr(lmi, "dilated_expr", lmi._dilated_expr_bmat)
    ref = _data(DesignProblem(hc, spec))
    assert list(new["dims"].psd) == list(ref["dims"].psd)
    assert (new["dims"].zero, new["dims"].nonneg) == (ref["dims"].zero, ref["dims"].nonneg)
    for k in ("A", "b", "c"):
        a, b = new[k], ref[k]
        a = a.toarray() if sp.issparse(a) else np.asarray(a)
        b = b.toarray() if sp.issparse(b) else np.asarray(b)
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, float(np.abs(b).max())))
