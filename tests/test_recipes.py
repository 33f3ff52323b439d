"""docs/recipes.md: the NumPy law, run as the page prints it, is the package's PDC law."""

import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from tsfm_jax.cli import main
from tsfm_jax.control import PDC
from tsfm_jax.plants import MassSpring
from tsfm_jax.synthesis import Design

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "tests" / "data" / "design_v2_mass_spring.json"


def recipe(name: str) -> str:
    text = (ROOT / "docs" / "recipes.md").read_text()
    m = re.search(rf"<!-- recipe: {name} -->\n```python\n(.*?)```", text, flags=re.S)
    assert m, f"docs/recipes.md has no block marked {name}"
    return m.group(1)


def test_numpy_law_is_the_pdc_law(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["export", str(DESIGN), "mass-spring", "--to", "npz", "--out", "design.npz"]) == 0
    code = recipe("numpy-law")
    assert len([ln for ln in code.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]) <= 16
    ns: dict = {}
    exec(compile(code, "recipes.md", "exec"), ns)  # noqa: S102 - the page's own code
    plant = MassSpring()
    bound = PDC.from_design(Design.from_json(DESIGN)).bind(plant)
    rng = np.random.default_rng(3)
    spread = []
    for _ in range(20):  # random states of the region (|x1| <= X1_bound, |x3| <= X3_bound)
        x = rng.uniform(-1, 1, 4) * np.array([plant.X1_bound, 2.0, plant.X3_bound, 2.0])
        z = np.array([x[0] ** 2, x[2] ** 2])
        h = ns["memberships"](z)
        np.testing.assert_allclose(h, np.asarray(plant.memberships(jnp.asarray(x))), rtol=1e-12, atol=1e-15)
        u = bound(0.0, jnp.asarray(x), bound.init_aux(0.0, jnp.asarray(x))).u
        np.testing.assert_allclose(ns["pdc"](x, z), np.asarray(u), rtol=1e-12)
        spread.append(h)
    assert np.ptp(np.array(spread), axis=0).min() > 0.1  # every rule's weight varies over the states
    np.testing.assert_allclose(ns["u"], ns["pdc"](ns["x"], np.array([ns["x"][0] ** 2, ns["x"][2] ** 2])))
    capsys.readouterr()


def test_glossary_claim_analysis_gamma_at_most_design_gamma():
    """docs/glossary.md#design-lmi-analysis-lmi: for the same gains the analysis LMI's gamma is at most the
    design LMI's, and both bound the true worst squared H2 norm of the frozen pair loops
    (here an independent Lyapunov solve per pair with SciPy)."""
    from scipy.linalg import solve_continuous_lyapunov

    from tsfm_jax.synthesis import certify_gains

    d, plant = Design.from_json(DESIGN), MassSpring()
    c = certify_gains(plant, d.K, ["z", "effort"])
    assert c.verified
    ts = plant.ts_model()
    for ch in ("z", "effort"):
        B2, C, D = (np.asarray(v) for v in ts.channel(ch))
        worst = 0.0
        for i in range(4):
            for j in range(4):
                A = np.asarray(ts.A[i]) + np.asarray(ts.B1[i]) @ d.K[j]
                Cc = C[i] + D[i] @ d.K[j]
                Wc = solve_continuous_lyapunov(A, -B2[i] @ B2[i].T)
                worst = max(worst, float(np.trace(Cc @ Wc @ Cc.T)))
        assert worst <= c.channels[ch].gamma * (1 + 1e-6) <= d.gamma[ch] * (1 + 1e-6), ch
        assert c.channels[ch].gamma < 0.7 * d.gamma[ch]  # well below, not only at most
