"""The simulation status (tsfm_jax.core.Status, an equinox Enumeration): its names are the
strings of the results files and the command line, each has a message, the integer codes
round-trip, and the statuses the closed loop sets are reached."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tsfm_jax.control import make_law
from tsfm_jax.core import STATUS_NAMES, SimResult, Status, status_code, status_from_code
from tsfm_jax.plants import MassSpring
from tsfm_jax.sim import make_config, simulate


def test_names_are_the_results_strings_and_every_status_has_a_message():
    # the strings written by SimResult.to_dict, `tsfm-jax simulate` / `sweep` and the sweep summaries
    assert STATUS_NAMES == ("ok", "max_steps", "diverged", "solver_failed")
    assert len(Status) == 4
    for i, name in enumerate(STATUS_NAMES):
        item = getattr(Status, name)
        assert int(status_code(item)) == i
        assert bool(status_from_code(i) == item)
        assert len(Status[item]) > 20 and Status[item] == Status[status_from_code(i)]
    assert "x_max" in Status[Status.diverged] and "max_steps" in Status[Status.max_steps]


def test_codes_round_trip_batched_and_through_jit():
    codes = np.array([0, 2, 2, 1, 3])
    item = status_from_code(codes)
    np.testing.assert_array_equal(np.asarray(status_code(item)), codes)
    np.testing.assert_array_equal(np.asarray(item == Status.diverged), codes == 2)
    back = jax.jit(lambda s: s)(item)  # a PyTree with one int leaf: passes jit, vmap, tree_map
    assert bool(jnp.all(back == item))
    picked = jax.vmap(lambda p: Status.where(p, Status.ok, Status.max_steps))(jnp.array([True, False]))
    np.testing.assert_array_equal(np.asarray(status_code(picked)), [0, 1])


@pytest.mark.parametrize("bad, match", [(np.array([0.0, 1.0]), "integer"), (np.array([0, 4]), "0..3"),
                                        (np.array([-1]), "0..3")])
def test_bad_codes_raise_naming_the_argument(bad, match):
    with pytest.raises(ValueError, match=f"code: .*{match}"):
        status_from_code(bad)


def _result(status):
    T, lead = 3, np.shape(status_code(status))
    z = jnp.zeros(lead + (T, 1))
    return SimResult(t=jnp.broadcast_to(jnp.arange(T, dtype=float), lead + (T,)), x=z, u=z, sigma=z, z=z, x_d=z,
                     h=z, in_region=jnp.ones(lead + (T,), bool), status=status,
                     left_region=jnp.zeros(lead, bool), n_steps=jnp.zeros(lead, int))


def test_result_reports_names_ok_and_json_strings():
    one = _result(Status.diverged)
    assert one.status_names() == "diverged" and not bool(one.ok) and one.to_dict()["status"] == "diverged"
    batch = _result(status_from_code([0, 1, 3]))
    assert batch.status_names() == ["ok", "max_steps", "solver_failed"]
    assert batch.ok.tolist() == [True, False, False] and batch.to_dict()["status"] == batch.status_names()


def test_max_steps_is_reached(ms_placement):
    """The step budget: 3 accepted steps cannot cover 5 s (ok and diverged are reached in
    test_sim_closed_loop / test_sim_fixed)."""
    res = simulate(MassSpring(), make_law("smc", ms_placement), make_config(5.0, n_save=5, max_steps=3))
    assert res.status_names() == "max_steps" and bool(res.status == Status.max_steps)
