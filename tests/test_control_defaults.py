"""The paper's law (eq. (24): per-rule switch, boundary layer of width 0.01, rho of Lemma 1 with
margin 0.1 and floor 0) is the default everywhere: the law classes, `make_law`, the CLI's
`simulate` / `sweep`, `refine`'s default Law record, `reproduce` and `plot.Explorer` build
the same law (compared leaf by leaf); and the law kinds have one definition."""

import json

import equinox as eqx
import numpy as np
import pytest

from tsfm_jax.control import (
    LAWS,
    SLIDING_LAWS,
    BoundaryLayer,
    LemmaOneGain,
    PerRule,
    SlidingMode,
    Tracking,
    make_law,
)
from tsfm_jax.plants import MassSpring


def _same(a, b) -> bool:
    return type(a) is type(b) and bool(eqx.tree_equal(a, b))


def test_the_class_defaults_are_eq24(ms_placement):
    law = SlidingMode.from_design(ms_placement)
    assert isinstance(law.mixing, PerRule)
    assert isinstance(law.switch, BoundaryLayer) and float(law.switch.width) == 1e-2
    assert isinstance(law.gain, LemmaOneGain) and (float(law.gain.margin), float(law.gain.floor)) == (0.1, 0.0)
    built = SlidingMode(K=law.K, S=law.S, lam=law.lam)
    explicit = SlidingMode(K=law.K, S=law.S, lam=law.lam, switch=BoundaryLayer(0.01),
                           gain=LemmaOneGain(margin=0.1, floor=0.0), mixing=PerRule())
    assert _same(law, built) and _same(law, explicit) and _same(law, make_law("smc", ms_placement))
    tr = Tracking.from_design(ms_placement)
    assert _same(tr.switch, law.switch) and _same(tr.gain, law.gain) and tr.generator is None
    assert _same(tr, make_law("tracking", ms_placement))


def _cli_law(tmp_path, design: dict, *args):
    from tsfm_jax.cli import build_parser
    from tsfm_jax.cli.simulate import law_from_file, law_kind
    from tsfm_jax.plants import MassSpring

    f = tmp_path / "design.json"
    f.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in design.items()}))
    a = build_parser().parse_args(["simulate", "mass-spring", "--design", str(f), *args])
    plant = MassSpring()
    return law_from_file(a.design, "--design", law_kind(a, plant), a.switch, a.width, plant, a.mixing)


def test_cli_defaults_are_the_class_defaults(tmp_path, ms_placement):
    """`tsfm-jax simulate` / `sweep` with no --switch / --width / --mixing: the same law as
    `SlidingMode.from_design` (smc) and `Tracking.from_design` (mass-spring's default law)."""
    assert _same(_cli_law(tmp_path, ms_placement, "--law", "smc"), SlidingMode.from_design(ms_placement))
    assert _same(_cli_law(tmp_path, ms_placement), Tracking.from_design(ms_placement))
    # the strings are parsed at the boundary into the parts
    other = _cli_law(tmp_path, ms_placement, "--law", "smc", "--switch", "exact", "--mixing", "blended")
    from tsfm_jax.control import Blended, ExactSwitch

    assert _same(other, SlidingMode.from_design(ms_placement, switch=ExactSwitch(), mixing=Blended()))
    wide = _cli_law(tmp_path, ms_placement, "--law", "tracking", "--width", "0.05", "--mixing", "blended")
    assert _same(wide, Tracking.from_design(ms_placement, switch=BoundaryLayer(0.05)))  # no mixing there


@pytest.mark.parametrize("kind", tuple(SLIDING_LAWS))
def test_refine_trains_through_the_class_default(kind, ms_placement):
    """refine's law (a template whose gains the training replaces; law=None: the plant's
    default kind from make_law) at the design's gains is make_law's."""
    from types import SimpleNamespace

    import jax.numpy as jnp

    from tsfm_jax.refinement.law import training_law, with_gains

    d = SimpleNamespace(**ms_placement)
    template = training_law(MassSpring(), d, make_law(kind, d))
    law = with_gains(template, jnp.asarray(d.K), jnp.asarray(d.S), jnp.asarray(d.lam))
    assert _same(law, make_law(kind, ms_placement))
    if kind == MassSpring().default_law():
        assert _same(training_law(MassSpring(), d), make_law(kind, ms_placement))


def test_reproduce_and_explorer_use_the_default(ms_placement):
    from tsfm_jax.plot import Explorer
    from tsfm_jax.reproduce._common import smc_law

    default = SlidingMode.from_design(ms_placement)
    assert _same(smc_law(ms_placement), default)
    ex = Explorer(MassSpring(), problem=object())  # the problem is not solved here
    assert _same(ex.law_of(ms_placement), default)
    custom = Explorer(MassSpring(), problem=object(), law=lambda d: SlidingMode.from_design(d, gain=LemmaOneGain(0.5)))
    assert float(custom.law_of(ms_placement).gain.margin) == 0.5
    with pytest.raises(ValueError, match="law"):
        Explorer(MassSpring(), problem=object(), law="lqr")


def test_one_table_of_law_kinds():
    """The CLI's --law choices, refine's kinds and make_law's come from one definition, the
    registry (`tsfm_jax.registry`): all laws for simulate / sweep, the sliding ones (tag
    "sliding", exactly the AbstractSlidingLaw subclasses) for refine."""
    from tsfm_jax import registry
    from tsfm_jax.cli import build_parser
    from tsfm_jax.control import AbstractSlidingLaw, law_class
    from tsfm_jax.refinement import api, config

    def law_choices(command):
        sub = next(a for a in build_parser()._actions if a.dest == "command").choices[command]
        return tuple(next(a for a in sub._actions if a.dest == "law").choices)

    assert tuple(LAWS) == registry.names("law") == ("pdc", "smc", "tracking")
    assert tuple(SLIDING_LAWS) == registry.names("law", tag="sliding") == ("smc", "tracking")
    assert tuple(SLIDING_LAWS) == tuple(k for k in LAWS if issubclass(law_class(k), AbstractSlidingLaw))
    assert law_choices("simulate") == law_choices("sweep") == tuple(LAWS)
    assert law_choices("refine") == tuple(SLIDING_LAWS)
    assert not hasattr(config, "LAWS") and not hasattr(api, "LAWS")  # one set of names: control's
