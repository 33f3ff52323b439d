"""A plant written from docs/OWN_PLANT.md alone (tests/test_guide_plant.py runs it through the
command line): a torque-driven inverted pendulum (no cart) with viscous friction and an
uncertain bob mass,

    theta'' = (g / l) sin(theta) - c theta' / (m l^2) + u / (m l^2) + w.

Premises: z1 = sin(theta)/theta (state), z2 = 1/m (parameter only).
"""

import equinox as eqx
import jax.numpy as jnp

from tsfm_jax.core import ChainGenerator, Sinusoid
from tsfm_jax.fuzzy import Channel, Premise, SectorSpec
from tsfm_jax.plants import AbstractPlant, param
from tsfm_jax.synthesis import Specification


class TorquePendulum(AbstractPlant):
    m: float = param(1.0, box=(0.8, 1.2), unit="kg", doc="bob mass")
    l: float = param(1.0, unit="m", doc="rod length")
    c: float = param(0.2, unit="N m s", doc="friction")
    g: float = 9.8
    theta_max: float = eqx.field(static=True, default=0.8)
    u_max: float = eqx.field(static=True, default=30.0)

    def vector_field(self, t, x, u):
        th, om = x[0], x[1]
        ml2 = self.m * self.l**2
        acc = self.g / self.l * jnp.sin(th) - self.c * om / ml2 + u[0] / ml2
        return jnp.stack([om, acc + self.disturbance(t, x)[0]])

    def disturbance(self, t, x):
        return jnp.where((t >= 0.5) & (t <= 1.0), 0.5, 0.0)[None]

    def actuator_term(self, x):
        return jnp.zeros(1)

    def outputs(self, x, u):
        return jnp.stack([x[0], u[0] / self.u_max])

    def initial_state(self):
        return jnp.array([0.4, 0.0])

    def sector(self):
        l2 = self.l**2

        def matrices(z):
            zero = jnp.zeros(())
            return {"A": jnp.array([[zero, zero + 1.0], [self.g / self.l * z[0], -self.c * z[1] / l2]]),
                    "B1": jnp.stack([zero, z[1] / l2])[:, None],
                    "B2": jnp.array([[0.0], [1.0]]),
                    "C": jnp.array([[1.0, 0.0], [0.0, 0.0]]),
                    "D": jnp.array([[0.0], [1.0 / self.u_max]])}

        return SectorSpec(
            premises=(Premise("sinc", lambda x, th: jnp.sinc(x[0] / jnp.pi)),
                      Premise("1/m", lambda x, th: 1.0 / th["m"])),
            matrices=matrices,
            n=2,
            region={0: (-self.theta_max, self.theta_max)},
            channels=(Channel("angle", (0,), (0,)), Channel("effort", (1,), (0,))),
            free_box=(-3.0, 3.0),
            input_box=(-30.0, 30.0),
        )

    def default_lam(self):
        return -3.0

    def design_spec(self):
        return Specification(objective=("angle",), bounds={"effort": 1.0})

    def default_horizon(self):
        return 4.0

    def tracking_generator(self):
        return ChainGenerator(reference=Sinusoid(amplitude=0.2, omega=1.0), n=2, y_index=0, v_index=1)
