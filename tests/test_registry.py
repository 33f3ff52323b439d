"""The registry of names (tsfm_jax.registry): a law and a solver added from a user's own file,
with no file of the package edited, are built by name (`make_law`, `synthesis.solver.from_name`),
run (a simulation, a design), and are choices of the command line; the registry itself checks
what it is given and imports nothing until a name is used."""

import sys
import textwrap

import numpy as np
import pytest

from tsfm_jax import registry

TOY_LAW = '''
"""A saturating PDC law: u = clip(sum_j h_j K_j x, -U_MAX, U_MAX)."""
import equinox as eqx
import jax.numpy as jnp

from tsfm_jax.control import AbstractLaw, LawOutput, blend, check_gains, design_arrays

U_MAX = 10.0


class SatTables(eqx.Module):
    K: object


class SaturatingPDC(AbstractLaw):
    K: object
    lam: object
    ctrl_plant: object = None

    def __check_init__(self):
        check_gains(self.K, None, self.lam, "SaturatingPDC")

    @classmethod
    def from_design(cls, design, *, ctrl_plant=None):
        K, _, lam = design_arrays(design)
        return cls(K=K, lam=lam, ctrl_plant=ctrl_plant)

    def tables(self, ctrl, h0):
        return SatTables(K=self.K)

    def evaluate(self, bound, t, x, aux):
        u = jnp.clip(blend(bound.memberships(x), bound.tab.K) @ x, -U_MAX, U_MAX)
        return LawOutput(u=u, sigma=jnp.zeros_like(u), x_d=jnp.zeros_like(x))
'''

TOY_SOLVER = '''
"""Clarabel, recording every solve it is asked for."""
import dataclasses

from tsfm_jax.synthesis.solver import AbstractSDPSolver, Clarabel

RUNS = []


@dataclasses.dataclass(frozen=True)
class RecordingClarabel(AbstractSDPSolver):
    name = "recording-clarabel"

    def solve(self, problem, what, variables=()):
        RUNS.append(what)
        return dataclasses.replace(Clarabel().solve(problem, what, variables), solver=self.name)
'''


@pytest.fixture
def user_files(tmp_path, monkeypatch):
    """The two toy files in a folder on sys.path, registered; unregistered afterwards."""
    (tmp_path / "toy_registry_laws.py").write_text(textwrap.dedent(TOY_LAW))
    (tmp_path / "toy_registry_solvers.py").write_text(textwrap.dedent(TOY_SOLVER))
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.register("law", "toy", "toy_registry_laws:SaturatingPDC")
    registry.register("solver", "toy", "toy_registry_solvers:RecordingClarabel")
    assert "toy_registry_laws" not in sys.modules  # registering imports nothing
    yield tmp_path
    registry.unregister("law", "toy")
    registry.unregister("solver", "toy")
    for mod in ("toy_registry_laws", "toy_registry_solvers"):
        sys.modules.pop(mod, None)


def test_a_registered_law_is_built_by_name_and_simulates(user_files):
    from tsfm_jax.control import LAWS, SLIDING_LAWS, make_law, placement_design
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.sim import make_config, simulate

    plant = MassSpring()
    d = placement_design(plant.ts_model(), -10.0)
    toy = make_law("toy", d)
    mod = sys.modules["toy_registry_laws"]
    assert type(toy) is mod.SaturatingPDC and LAWS["toy"] is mod.SaturatingPDC
    assert "toy" in LAWS and "toy" not in SLIDING_LAWS  # the live views see the new row
    cfg = make_config(1.0, n_save=21)
    pdc = simulate(plant, make_law("pdc", d), cfg)
    sat = simulate(plant, toy, cfg)
    assert bool(sat.ok)
    assert np.max(np.abs(np.asarray(pdc.u))) > 2 * mod.U_MAX  # the plain PDC goes beyond the limit here
    np.testing.assert_array_less(np.abs(np.asarray(sat.u)), mod.U_MAX + 1e-12)  # the toy law's clip ran
    np.testing.assert_allclose(np.abs(np.asarray(sat.u)).max(), mod.U_MAX)
    with pytest.raises(ValueError, match="switch: the SaturatingPDC law"):  # its from_design takes no switch
        from tsfm_jax.control import BoundaryLayer

        make_law("toy", d, switch=BoundaryLayer())


def test_a_registered_law_is_a_choice_of_the_command_line(user_files, tmp_path, capsys):
    import json

    from tsfm_jax.cli import main
    from tsfm_jax.control import placement_design
    from tsfm_jax.plants import MassSpring

    d = placement_design(MassSpring().ts_model(), -10.0)
    f = tmp_path / "d.json"
    f.write_text(json.dumps({k: np.asarray(v).tolist() for k, v in d.items()}))
    out = tmp_path / "s.json"
    assert main(["simulate", "mass-spring", "--design", str(f), "--law", "toy", "--horizon", "0.5",
                 "--n-save", "11", "--out", str(out), "--quiet"]) == 0
    with np.load(tmp_path / "s.npz") as z:
        assert np.max(np.abs(z["u"])) == pytest.approx(sys.modules["toy_registry_laws"].U_MAX)
    assert json.loads(out.read_text())["law"] == "toy"


def test_a_registered_solver_is_found_by_name_and_designs(user_files):
    from tsfm_jax.fuzzy import TSModel
    from tsfm_jax.synthesis import Clarabel, Specification, design
    from tsfm_jax.synthesis.solver import from_name

    model = TSModel(A=np.array([[[0.0, 1.0], [-1.0, -1.0]]]), B1=np.array([[[0.0], [1.0]]]),
                    B2=np.array([[[0.0], [1.0]]]), C=np.array([[[1.0, 0.0], [0.0, 0.0]]]),
                    D=np.array([[[0.0], [1.0]]]))
    spec = Specification(objective=("z",))
    solver = from_name("toy")
    mod = sys.modules["toy_registry_solvers"]
    assert type(solver) is mod.RecordingClarabel and mod.RUNS == []
    d = design(model, -3.0, spec, solver=solver)
    assert mod.RUNS, "the registered solver was not called"
    ref = design(model, -3.0, spec, solver=Clarabel())
    assert d.verified and d.gamma["z"] == pytest.approx(ref.gamma["z"], rel=1e-6)
    np.testing.assert_allclose(d.K, ref.K, rtol=1e-5, atol=1e-8)


def test_registered_names_are_parser_choices(user_files):
    from tsfm_jax.cli import build_parser

    def choices(command, dest):
        sub = next(a for a in build_parser()._actions if a.dest == "command").choices[command]
        return tuple(next(a for a in sub._actions if a.dest == dest).choices)

    assert choices("design", "solver")[-1] == "toy" and choices("simulate", "law")[-1] == "toy"
    assert "toy" not in choices("refine", "law")  # not tagged "sliding"


def test_register_checks_its_arguments_and_keeps_the_built_ins():
    with pytest.raises(ValueError, match="kind: must be one of"):
        registry.register("controller", "x", "m:C")
    with pytest.raises(ValueError, match="name: must be lowercase"):
        registry.register("law", "My Law", "m:C")
    with pytest.raises(ValueError, match="target: must be 'module.path:attribute'"):
        registry.register("law", "mine", "m.C")
    with pytest.raises(ValueError, match="name: law 'smc' is already registered as 'tsfm_jax.control.smc:SlidingMode'"):
        registry.register("law", "smc", "my_laws:Other")
    with pytest.raises(ValueError, match="name: law 'smc' is built in"):
        registry.unregister("law", "smc")
    with pytest.raises(ValueError, match=r"kind: expected one of \('pdc', 'smc', 'tracking'\), got 'lqr'"):
        registry.load("law", "lqr", "kind")
    registry.register("law", "smc", "tsfm_jax.control.smc:SlidingMode", tags=("sliding",))  # the same row: a no-op
    assert registry.names("law") == ("pdc", "smc", "tracking")


def test_a_broken_row_is_named_when_used(monkeypatch, tmp_path):
    from tsfm_jax.control import make_law, placement_design
    from tsfm_jax.plants import MassSpring
    from tsfm_jax.synthesis.solver import from_name

    (tmp_path / "toy_registry_misc.py").write_text("class NotALaw:\n    pass\n\n\nclass NotASolver:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    d = placement_design(MassSpring().ts_model(), -10.0)
    rows = [("law", "missing", "toy_registry_nowhere:Law"), ("law", "plain", "toy_registry_misc:NotALaw"),
            ("law", "untagged", "tsfm_jax.control.smc:SlidingMode"), ("solver", "plain", "toy_registry_misc:NotASolver")]
    try:
        for kind, name, target in rows:
            registry.register(kind, name, target)
        with pytest.raises(ValueError, match="law 'missing': cannot import module 'toy_registry_nowhere'"):
            make_law("missing", d)
        with pytest.raises(ValueError, match="kind: 'plain' is registered as 'toy_registry_misc:NotALaw', which is "
                                             "not an AbstractLaw"):
            make_law("plain", d)
        with pytest.raises(ValueError, match=r"register it with tags=\('sliding',\)"):
            make_law("untagged", d)
        with pytest.raises(ValueError, match="--solver: 'plain' is registered as 'toy_registry_misc:NotASolver'"):
            from_name("plain", "--solver")
    finally:
        for kind, name, _ in rows:
            registry.unregister(kind, name)
        sys.modules.pop("toy_registry_misc", None)
    assert registry.names("law") == ("pdc", "smc", "tracking") and registry.names("solver")[-1] == "ipm"
