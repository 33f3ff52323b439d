"""`tsfm-jax refine --no-saturation` and the refined file's `saturate` key (issue 17 item 4):
the flag reaches Simulation(saturate=False); the key is written only when false and reads
back (older files, without it, mean the limits were applied)."""

import argparse

from tsfm_jax.cli import refine as cli_refine
from tsfm_jax.refine import RefineConfig
from tsfm_jax.refine.config import Adam, Guards, Law, Objective, Sampling, Simulation


def _args(argv):
    p = argparse.ArgumentParser()
    cli_refine.add_parser(p.add_subparsers(dest="cmd"))
    return p.parse_args(["refine", "mass-spring", "--design", "d.json", *argv])


def test_no_saturation_flag():
    assert _args([]).saturate is True
    assert _args(["--no-saturation"]).saturate is False


def test_saturate_key_written_only_when_false_and_read_back():
    def cfg(sat):
        return RefineConfig(optimiser=Adam(), sampling=Sampling(), objective=Objective(), guards=Guards(),
                            simulation=Simulation(t1=3.0, saturate=sat), law=Law(kind="smc"), plant="MassSpring", cost="")

    on, off = cfg(True).to_dict(), cfg(False).to_dict()
    assert "saturate" not in on and off["saturate"] is False
    assert RefineConfig.from_dict(off).simulation.saturate is False
    assert RefineConfig.from_dict(on).simulation.saturate is True
