"""`tsfm-jax refine --no-saturation` and the refined file's `saturate` key (issue 17 item 4):
the flag reaches the SimConfig (default_simulation(saturate=False)); the refined file's
simulation record writes it and reads it back."""

import argparse

from tsfm_jax.cli import refine as cli_refine
from tsfm_jax.plants import MassSpring
from tsfm_jax.refinement import Objective, RefineConfig, Sampling, Uncapped, default_simulation
from tsfm_jax.refinement.result import describe_simulation


def _args(argv):
    p = argparse.ArgumentParser()
    cli_refine.add_parser(p.add_subparsers(dest="cmd"))
    return p.parse_args(["refine", "mass-spring", "--design", "d.json", *argv])


def test_no_saturation_flag():
    assert _args([]).saturate is True
    assert _args(["--no-saturation"]).saturate is False


def test_saturate_key_written_and_read_back():
    def cfg(sat):
        sim = default_simulation(MassSpring(), 3.0, saturate=sat)
        assert sim.saturate is sat and sim.t1 == 3.0
        return RefineConfig(optimizer={"steps": 1}, cases=Sampling(), simulation=describe_simulation(sim),
                            objective=Objective(), certification=Uncapped(), law={"type": "Tracking"}, lam=None,
                            plant="MassSpring", cost="")

    on, off = cfg(True).to_dict(), cfg(False).to_dict()
    assert on["simulation"]["saturate"] is True and off["simulation"]["saturate"] is False
    assert RefineConfig.from_dict(off).simulation["saturate"] is False
    assert RefineConfig.from_dict(on) == cfg(True)
