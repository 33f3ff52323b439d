import json

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsfm_jax.fuzzy import Channel, TSModel, normalized_memberships, sector_weights


@given(st.floats(-3, 3), st.floats(-2, 0), st.floats(0.1, 2))
@settings(max_examples=50, deadline=None)
def test_sector_weights_reconstruct(theta, lo, width):
    hi = lo + width
    w = np.asarray(sector_weights(jnp.asarray(theta), lo, hi))
    assert w.sum() == pytest.approx(1.0)
    assert w[0] * lo + w[1] * hi == pytest.approx(theta, abs=1e-12)
    inside = lo <= theta <= hi
    assert bool(np.all((w >= -1e-15) & (w <= 1 + 1e-15))) == inside or abs(theta - lo) < 1e-12 or abs(theta - hi) < 1e-12


def test_sector_weights_rejects_empty_sector():
    with pytest.raises(ValueError, match="hi > lo"):
        sector_weights(jnp.asarray(0.0), 1.0, 1.0)


def test_product_inference_is_a_partition_of_unity():
    rules = jnp.array([[0, 0], [0, 1], [1, 0], [1, 1]])
    w = jnp.array([[0.3, 0.7], [0.9, 0.1]])
    h = np.asarray(normalized_memberships(w, rules))
    np.testing.assert_allclose(h, [0.27, 0.03, 0.63, 0.07])
    np.testing.assert_allclose(h.sum(), 1.0)


def _model(r=2, n=3, m=1, p=1, q=2):
    rng = np.random.default_rng(0)
    return dict(A=rng.normal(size=(r, n, n)), B1=rng.normal(size=(r, n, m)), B2=rng.normal(size=(r, n, p)),
                C=rng.normal(size=(r, q, n)), D=rng.normal(size=(r, q, m)))


def test_tsmodel_blend_and_channel():
    mats = _model()
    model = TSModel(**{k: jnp.asarray(v) for k, v in mats.items()},
                    channels=(Channel("a", (1,), (0,)),))
    A, *_ = model.blend(jnp.array([0.25, 0.75]))
    np.testing.assert_allclose(A, 0.25 * mats["A"][0] + 0.75 * mats["A"][1])
    B2c, Cc, Dc = model.channel("a")
    np.testing.assert_allclose(Cc, mats["C"][:, 1:2, :])
    with pytest.raises(ValueError, match="no channel named 'b'"):
        model.channel("b")


@pytest.mark.parametrize(
    "key,shape,match",
    [("B1", (2, 4, 1), "B1 has shape"), ("A", (2, 3, 4), "A must be"), ("D", (2, 2, 2), "D has shape"),
     ("C", (3, 2, 3), "C has shape")],
)
def test_tsmodel_rejects_mismatched_shapes(key, shape, match):
    mats = _model()
    mats[key] = np.zeros(shape)
    with pytest.raises(ValueError, match=match):
        TSModel(**{k: jnp.asarray(v) for k, v in mats.items()})


def test_tsmodel_rejects_nonfinite_and_bad_channel():
    mats = _model()
    mats["A"][0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="A contains NaN"):
        TSModel(**{k: jnp.asarray(v) for k, v in mats.items()})
    mats = _model()
    with pytest.raises(ValueError, match="z_rows"):
        TSModel(**{k: jnp.asarray(v) for k, v in mats.items()}, channels=(Channel("x", (5,), (0,)),))


def test_model_file_round_trip_and_errors(tmp_path):
    mats = _model()
    model = TSModel(**{k: jnp.asarray(v) for k, v in mats.items()})
    f = tmp_path / "m.json"
    model.to_json(f)
    back = TSModel.from_json(f)
    np.testing.assert_allclose(back.A, mats["A"])
    assert back.channel_names == ("z",)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        TSModel.from_json(bad)
    bad.write_text(json.dumps({"A": mats["A"].tolist()}))
    with pytest.raises(ValueError, match=r"lacks key\(s\) \['B1', 'B2', 'C', 'D'\]"):
        TSModel.from_json(bad)
    with pytest.raises(ValueError, match="does not exist"):
        TSModel.from_json(tmp_path / "nope.json")
