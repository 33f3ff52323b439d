"""A refined design file carries its own certificate: the analysis-LMI X of every channel
(checked here on the returned numbers) and both sliding matrices."""

import numpy as np

from tsfm_jax.design import Design, design
from tsfm_jax.design.lmi import analysis_num, definiteness_margin
from tsfm_jax.plants import MassSpring
from tsfm_jax.refine import refined_design


def test_refined_design_carries_x_that_certifies_its_gamma(tmp_path):
    plant = MassSpring()
    model = plant.ts_model()
    d = design(plant, -10.0, **plant.design_spec())
    r = refined_design(model, d, d.K, d.G, d.Y, d.H, d.L, d.F)
    assert r.verified and set(r.X) == set(r.gamma) == {"z", "effort"}
    A, B1 = np.asarray(model.A), np.asarray(model.B1)
    for c, g in r.gamma.items():
        _, C, D = (np.asarray(a) for a in model.channel(c))
        X = r.X[c]
        assert np.min(np.linalg.eigvalsh(X)) > 0
        worst = min(definiteness_margin(-analysis_num(A[i] + B1[i] @ r.K[j], C[i] + D[i] @ r.K[j], X, g))
                    for i in range(model.r) for j in range(model.r))
        assert worst > 0, (c, worst)
    assert r.S_lmi is not None and r.S_lmi.shape == r.S.shape
    np.testing.assert_allclose(np.einsum("rmn,rnk->rmk", r.S_lmi, B1), np.broadcast_to(np.eye(1), (4, 1, 1)),
                               atol=1e-6)
    r.to_json(tmp_path / "r.json")
    back = Design.from_json(tmp_path / "r.json")
    np.testing.assert_allclose(back.X["z"], r.X["z"])
