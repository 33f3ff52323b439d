"""reproduce/example2_peak.py: the road energy of the bump that turns the certified
energy-to-peak gain into a bound on every constraint ratio (closed form of the cosine bump)."""

import dataclasses

import numpy as np
import pytest

from tsfm_jax.plants import HalfCar
from tsfm_jax.reproduce.example2_peak import road_energy


def test_road_energy_is_the_cosine_bumps_closed_form():
    p = HalfCar()
    h, L, V = float(p.bump_height), float(p.bump_length), float(p.speed)
    # each wheel: w = (h/2)(2 pi V / L) sin(2 pi V t / L) for L / V seconds; energy (h pi V / L)^2 L / (2 V)
    per_wheel = (h * np.pi * V / L) ** 2 * L / (2 * V)
    assert road_energy(p) == pytest.approx(np.sqrt(2 * per_wheel), rel=1e-6)
    # a slower car meets the same bump with less road-velocity energy (V^(1/2))
    slow = dataclasses.replace(p, speed=V / 4)
    assert road_energy(slow, t1=6.0) == pytest.approx(np.sqrt(2 * per_wheel) / 2, rel=1e-5)
