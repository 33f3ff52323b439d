"""A 4-state flexible-joint arm written from docs/OWN_PLANT.md alone (issue 26's test plant):
link angle q1 driven through a torsional spring k by a motor of inertia J2 (1/J2 = 250),

    J1 q1'' = -mgl sin(q1) - k (q1 - q2) + w,     J2 q2'' = k (q1 - q2) + u,

x = (q1, q1', q2, q2'), u the motor torque (N m, |u| <= 2 N m), w a torque gust on the link.
Premises: z1 = mgl sin(q1) / (q1 J1) (the state premise, on |q1| <= q1_max) and z2 = k / J1
(the uncertain stiffness): 4 rules. Channels: "angle" (q1) and "effort" (u / u_max)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from tsfm_jax.core.initial_set import InitialSet
from tsfm_jax.fuzzy import Channel, Premise, SectorSpec
from tsfm_jax.plants import AbstractPlant, param
from tsfm_jax.synthesis import Specification


class FlexibleArm(AbstractPlant):
    mgl: float = param(0.5, box=(0.4, 0.6), unit="N m", doc="gravity torque scale m g l")
    k: float = param(2.0, box=(1.5, 2.5), unit="N m/rad", doc="joint stiffness")
    J1: float = param(0.02, unit="kg m^2", doc="link inertia")
    J2: float = param(0.004, unit="kg m^2", doc="motor inertia (1/J2 = 250)")
    gust: float = param(0.0, unit="N m", doc="peak of the link torque gust")
    q1_max: float = eqx.field(static=True, default=1.0)
    u_max: float = eqx.field(static=True, default=2.0)

    def vector_field(self, t, x, u):
        q1, w1, q2, w2 = x
        acc1 = (-self.mgl * jnp.sin(q1) - self.k * (q1 - q2) + self.disturbance(t, x)[0]) / self.J1
        acc2 = (self.k * (q1 - q2) + u[0]) / self.J2
        return jnp.stack([w1, acc1, w2, acc2])

    def disturbance(self, t, x):
        on = (t >= 1.0) & (t <= 1.5)
        return jnp.where(on, self.gust * jnp.sin(jnp.pi * (t - 1.0) / 0.5) ** 2, 0.0)[None]

    def actuator_term(self, x):
        return jnp.zeros(1)

    def outputs(self, x, u):
        return jnp.stack([x[0], u[0] / self.u_max])

    def initial_state(self):
        return jnp.array([0.8, 0.0, 0.8, 0.0])

    def initial_set(self):
        return InitialSet.box([-0.3, -0.5, -0.3, -0.5], [0.3, 0.5, 0.3, 0.5])

    def sector(self):
        def z1(x, th):
            return th["mgl"] * jnp.sinc(x[0] / jnp.pi) / self.J1

        def z2(x, th):
            return th["k"] / self.J1

        def matrices(z):
            r = self.J1 / self.J2
            o = jnp.zeros(())
            return {"A": jnp.array([[o, o + 1.0, o, o], [-z[0] - z[1], o, z[1], o], [o, o, o, o + 1.0],
                                    [r * z[1], o, -r * z[1], o]]),
                    "B1": jnp.array([[0.0], [0.0], [0.0], [1.0 / self.J2]]),
                    "B2": jnp.array([[0.0], [1.0 / self.J1], [0.0], [0.0]]),
                    "C": jnp.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]),
                    "D": jnp.array([[0.0], [1.0 / self.u_max]])}

        return SectorSpec(premises=(Premise("mgl sinc(q1)/J1", z1), Premise("k/J1", z2)), matrices=matrices, n=4,
                          region={0: (-self.q1_max, self.q1_max)},
                          channels=(Channel("angle", (0,), (0,)), Channel("effort", (1,), (0,))),
                          state_names=("q1", "q1'", "q2", "q2'"), free_box=(-3.0, 3.0), input_box=(-2.0, 2.0))

    def default_lam(self):
        return -5.0

    def design_spec(self):
        return Specification(objective=("angle",), bounds={"effort": 400.0})

    def default_horizon(self):
        return 5.0
