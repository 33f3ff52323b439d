"""Property tests (hypothesis) of the file loaders: a model file (TSModel.from_dict /
from_json, the CLI's MODEL argument) and a design file (Design.from_dict / from_json, both
formats) either load or raise ONE ValueError line (the CLI: one UserError line) that names
the key. Inputs: arbitrary JSON values, arbitrary objects over the real keys, and valid files
with one key deleted or its value replaced. The reference for "names the key" is the path
the test itself mutated."""

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tsfm_jax.cli._common import UserError, load_model
from tsfm_jax.fuzzy import Channel, TSModel
from tsfm_jax.synthesis import Design

DATA = Path(__file__).parent / "data"
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(allow_nan=False, width=32)
    | st.sampled_from(["", "x", "nan", "inf", "z", "dilated", "optimal"]),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
    max_leaves=12)


def _valid_model() -> dict:
    rng = np.random.default_rng(0)
    A = rng.normal(size=(2, 2, 2))
    m = TSModel(A=A, B1=rng.normal(size=(2, 2, 1)), B2=rng.normal(size=(2, 2, 1)), C=rng.normal(size=(2, 2, 2)),
                D=rng.normal(size=(2, 2, 1)), channels=(Channel("y", (0,), (0,)), Channel("u", (1,), (0,), "effort")),
                state_names=("q", "v"), input_names=("F",), output_names=("y", "u"))
    return json.loads(json.dumps(m.to_dict()))


def _design_docs() -> dict[str, dict]:
    """The design file of tests/data (written before the spec's certificate and peak-tangent
    keys existed) and the same design written now."""
    old = json.loads((DATA / "design_v2_mass_spring.json").read_text())
    from tsfm_jax._io import jsonable

    new = json.loads(json.dumps(jsonable(Design.from_dict(copy.deepcopy(old)).to_dict())))
    return {"format 2": new, "format 2, older keys": old}


MODEL = _valid_model()
DESIGNS = _design_docs()


def _paths(doc, prefix=()):
    """Every dict key path of `doc`, and the first element of every list (mutation sites)."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list) and doc:
        out.append(prefix + (0,))
        out += _paths(doc[0], prefix + (0,))
    return out


def _mutate(doc, path, value, delete):
    doc = copy.deepcopy(doc)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if delete and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return doc


def _named(msg: str, path) -> bool:
    """The message names the key: the nearest dict key on the mutated path (or the object
    holding it) appears as a word."""
    keys = [k for k in path if isinstance(k, str)][-2:]
    return any(re.search(rf"(?<![\w]){re.escape(k)}(?![\w])", msg) for k in keys)


def _one_line_value_error(fn, arg):
    """Returns the loaded object, or the message of the ValueError it raised (checked to be one
    line); any other exception fails the test."""
    try:
        return fn(arg), None
    except ValueError as e:
        msg = str(e)
        assert msg and "\n" not in msg, repr(msg)
        return None, msg


# ---- model files --------------------------------------------------------------------------
@SETTINGS
@given(doc=JSON | st.dictionaries(st.sampled_from(sorted(MODEL)) | st.text(max_size=2), JSON, max_size=7))
def test_model_loader_on_arbitrary_json(doc):
    obj, msg = _one_line_value_error(TSModel.from_dict, doc)
    assert obj is None or isinstance(obj, TSModel)
    if obj is None and isinstance(doc, dict):
        assert re.search(r"\b(A|B1|B2|C|D|channels|state_names|input_names|output_names)\b", msg), msg


MODEL_PATHS = _paths(MODEL)


@SETTINGS
@given(path=st.sampled_from(MODEL_PATHS), value=JSON, delete=st.booleans())
def test_model_loader_on_a_mutated_file(path, value, delete):
    doc = _mutate(MODEL, path, value, delete)
    obj, msg = _one_line_value_error(TSModel.from_dict, doc)
    if obj is None:
        assert _named(msg, path), (path, msg)
    else:
        assert isinstance(obj, TSModel)


@SETTINGS
@given(path=st.sampled_from(MODEL_PATHS), value=JSON, delete=st.booleans())
def test_cli_model_argument_is_one_user_error_line(tmp_path_factory, path, value, delete):
    f = tmp_path_factory.mktemp("model") / "model.json"
    f.write_text(json.dumps(_mutate(MODEL, path, value, delete)))
    try:
        plant, model = load_model(str(f))
    except UserError as e:
        msg = str(e)
        assert msg.startswith("MODEL: ") and "\n" not in msg and _named(msg, path), (path, msg)
    else:
        assert plant is None and isinstance(model, TSModel)


def test_model_file_that_is_not_json_or_not_utf8(tmp_path):
    for content in (b"{\"A\": [1, 2", b"\xff\xfe\x00garbage", b""):
        f = tmp_path / "m.json"
        f.write_bytes(content)
        with pytest.raises(ValueError, match="model file") as e:
            TSModel.from_json(f)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="model file"):
        TSModel.from_json(tmp_path)  # a directory


# ---- design files -------------------------------------------------------------------------
@SETTINGS
@given(doc=JSON | st.dictionaries(st.sampled_from(sorted(DESIGNS["format 2"])) | st.text(max_size=2), JSON,
                                  max_size=6))
def test_design_loader_on_arbitrary_json(doc):
    obj, msg = _one_line_value_error(Design.from_dict, doc)
    assert obj is None or isinstance(obj, Design)
    if obj is None:
        assert msg.startswith("design"), msg


@pytest.mark.parametrize("fmt", sorted(DESIGNS))
@SETTINGS
@given(data=st.data(), value=JSON, delete=st.booleans())
def test_design_loader_on_a_mutated_file(fmt, data, value, delete):
    base = DESIGNS[fmt]
    path = data.draw(st.sampled_from(_paths(base)))
    doc = _mutate(base, path, value, delete)
    obj, msg = _one_line_value_error(Design.from_dict, doc)
    if obj is None:
        assert _named(msg, path), (path, msg)
    else:
        assert isinstance(obj, Design)


@pytest.mark.parametrize("fmt", sorted(DESIGNS))
@pytest.mark.parametrize("value", [[], [1.0, 2.0], [[[]]]])
def test_design_loader_names_k_for_a_gain_array_of_the_wrong_shape(fmt, value):
    """K = [] in a design file once raised "checks.eig.per_rule[3].multiplicity: tuple index
    out of range" (a later key read K's missing axis); found by the property test above. Every
    shape that is not (r, m, n) with r, m, n >= 1 is refused naming K."""
    path = ("gains", "K")
    obj, msg = _one_line_value_error(Design.from_dict, _mutate(DESIGNS[fmt], path, value, False))
    assert obj is None and re.search(r"(?<![\w])K(?![\w])", msg), msg


def test_design_loader_names_the_key_for_each_kind_of_mistake():
    """Hand-picked cases (the reference: the key each one breaks)."""
    d = DESIGNS["format 2"]
    cases = {("gains", "lam"): None, ("gains", "K"): "abc", ("certificate", "channels"): 3,
             ("spec", "bounds"): ["x"], ("certificate", "solver"): "fast", ("seconds",): 5}
    for path, value in cases.items():
        doc = _mutate(d, path, value, delete=value is None)
        with pytest.raises(ValueError) as e:
            Design.from_dict(doc)
        assert "\n" not in str(e.value) and _named(str(e.value), path), (path, str(e.value))
    with pytest.raises(ValueError, match="format"):
        Design.from_dict({**d, "format": 7})
