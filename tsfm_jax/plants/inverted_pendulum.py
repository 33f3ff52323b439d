"""The inverted pendulum on a cart (Tanaka & Wang's benchmark; docs/OWN_PLANT.md worked example).

States x = (theta, theta') (pendulum angle from upright, rad; angular velocity, rad/s),
input u = force on the cart (N), disturbance w = an angular-acceleration gust (rad/s^2):

    theta'' = (g sin(theta) - a m l theta'^2 sin(2 theta)/2 - a cos(theta) u)
              / (4 l / 3 - a m l cos^2(theta)) + w,          a = 1 / (m + M),

pendulum mass m = 2 kg, cart mass M = 8 kg, half length l = 0.5 m (2l = 1 m), g = 9.8 m/s^2.

Exact sector model (built by `fuzzy.sector_model` from `sector()`), with
den(theta) = 4l/3 - a m l cos^2(theta):

    z1 = g (sin(theta)/theta) / den,     z2 = a cos(theta) / den,
    A(z) = [[0, 1], [z1, 0]],  B1(z) = [[0], [-z2]],  B2 = [[0], [1]],
    g(x) = m l theta'^2 sin(theta)   (so B1(z) g(x) = -a m l theta'^2 sin(2 theta)/2 / den),

the theta'^2 term being the matched term the sliding gain rho must dominate (Lemma 1).
Both premises depend on theta and on the uncertain (m, M) only; their bounds over
|theta| <= theta_max and the (m, M) box are computed by the library (dense grid + local
optimiser, outward margin 1e-9). 4 rules in the default order.

Outputs z = (theta, u / u_max): channel "angle" (row 0) and channel "effort" (row 1),
both driven by w.

Choices (and why):
- region |theta| <= theta_max = 0.5 rad (29 deg). The design LMIs (a common Lyapunov
  matrix for every rule pair, eqs. (26)-(51)) need the rules' control authority z2 to
  vary little: measured with the default box, lambda = -4 and the effort bound 1, the
  structured design is feasible at theta_max = 0.5 (effort gamma 0.20, certified) and 0.6
  (effort 0.88, at the edge), infeasible from 0.7 on; even the unstructured PDC design is
  infeasible at 1.0. The classic 88 deg region makes z2 nearly vanish at the edge (a rule
  with almost no control authority). The simulations start at theta = 0.3 rad.
- box m in [1.5, 2.5] kg, M in [6, 10] kg (+-25 % around Tanaka & Wang's values).
- lambda = -4 (`default_lam`): of the order of the open-loop unstable pole
  sqrt(z1) ~ 4.2 rad/s, so the sliding dynamics are about as fast as the plant and the
  force stays moderate (a much faster lambda needs much larger forces).
- specification (`design_spec`): minimize the angle channel's squared H2 norm with the
  effort channel u / u_max (u_max = 200 N) bounded by 1. The angle channel alone has
  D = 0 (cheap control: the infimum is approached by unbounded gains); the effort bound
  makes the problem well posed.
- reference of the tracking law: theta_ref(t) = 0.2 sin(t) (|theta_ref| <= 0.2 rad).
- force_limit (default None: no actuator limit, the figures of the docs): a cart force
  limit |u| <= force_limit N, declared by `actuator_limits()`, so the simulation saturates
  the command (docs/OWN_PLANT.md, "Actuator limits"). It is not u_max, the scale of the
  effort channel of the design.
"""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..core.reference import ChainGenerator, Sinusoid
from ..core.signals import reaching_time
from ..fuzzy import Channel, Premise, SectorSpec
from ._base import AbstractPlant, param

CHANNELS = (
    Channel("angle", (0,), (0,), "pendulum angle theta (rad)"),
    Channel("effort", (1,), (0,), "cart force u / u_max"),
)


@final
class InvertedPendulum(AbstractPlant):
    """Inverted pendulum on a cart; m and M are the uncertain parameters."""

    m: float | jnp.ndarray = param(2.0, box=(1.5, 2.5), unit="kg", doc="pendulum mass")
    M: float | jnp.ndarray = param(8.0, box=(6.0, 10.0), unit="kg", doc="cart mass")
    l: float | jnp.ndarray = param(0.5, unit="m", doc="half length of the pendulum")
    g: float | jnp.ndarray = param(9.8, unit="m/s^2", doc="gravity")
    gust: float | jnp.ndarray = param(1.0, unit="rad/s^2", doc="peak of the gust disturbance")
    theta_max: float = eqx.field(static=True, default=0.5)
    u_max: float = eqx.field(static=True, default=200.0)
    theta0: float = eqx.field(static=True, default=0.3)
    force_limit: float | None = eqx.field(static=True, default=None)

    def check_settings(self):
        if not 0 < self.theta_max < np.pi / 2:
            raise ValueError(f"InvertedPendulum: theta_max must be in (0, pi/2), got {self.theta_max}")
        if not self.u_max > 0:
            raise ValueError(f"InvertedPendulum: u_max must be > 0, got {self.u_max}")
        if self.force_limit is not None and not float(self.force_limit) > 0:  # NaN fails too
            raise ValueError(f"InvertedPendulum: force_limit must be > 0 (N) or None, got {self.force_limit}")

    # the nonlinear plant -----------------------------------------------------------------------
    def _den(self, theta, m, M):
        a = 1.0 / (m + M)
        return 4.0 * self.l / 3.0 - a * m * self.l * jnp.cos(theta) ** 2

    def vector_field(self, t, x, u):
        th, om = x[0], x[1]
        m, M, l = self.m, self.M, self.l
        a = 1.0 / (m + M)
        acc = (self.g * jnp.sin(th) - a * m * l * om**2 * jnp.sin(2 * th) / 2 - a * jnp.cos(th) * u[0]) / self._den(
            th, m, M)
        return jnp.stack([om, acc + self.disturbance(t, x)[0]])

    def disturbance(self, t, x):
        """A smooth gust sin^2 pulse of peak `gust` rad/s^2 on 1 <= t <= 1.5 s."""
        on = (t >= 1.0) & (t <= 1.5)
        return jnp.where(on, self.gust * jnp.sin(jnp.pi * (t - 1.0) / 0.5) ** 2, 0.0)[None]

    def actuator_term(self, x):
        """g(x) = m l theta'^2 sin(theta) (module docstring)."""
        return (self.m * self.l * x[1] ** 2 * jnp.sin(x[0]))[None]

    def outputs(self, x, u):
        return jnp.stack([x[0], u[0] / self.u_max])

    def initial_state(self):
        return jnp.array([self.theta0, 0.0])

    def actuator_limits(self):
        """|u| <= force_limit N on the cart force, or None (no limit, the default)."""
        if self.force_limit is None:
            return None
        f = float(self.force_limit)
        return np.array([-f]), np.array([f])

    # the T-S model -------------------------------------------------------------------------------
    def _z1(self, x, th):
        theta = x[0]
        return self.g * jnp.sinc(theta / jnp.pi) / self._den(theta, th["m"], th["M"])

    def _z2(self, x, th):
        theta = x[0]
        return jnp.cos(theta) / (th["m"] + th["M"]) / self._den(theta, th["m"], th["M"])

    def sector(self) -> SectorSpec:
        zero = jnp.zeros(())
        return SectorSpec(
            premises=(Premise("g sinc(theta)/den", self._z1), Premise("a cos(theta)/den", self._z2)),
            matrices=lambda z: {"A": jnp.array([[zero, zero + 1.0], [z[0], zero]]),
                                "B1": jnp.stack([zero, -z[1]])[:, None],
                                "B2": jnp.array([[0.0], [1.0]]),
                                "C": jnp.array([[1.0, 0.0], [0.0, 0.0]]),
                                "D": jnp.array([[0.0], [1.0 / self.u_max]])},
            n=2,
            region={0: (-self.theta_max, self.theta_max)},
            channels=CHANNELS,
            state_names=("theta", "theta'"),
            input_names=("u cart force",),
            output_names=("theta", "u / u_max"),
            free_box=(-3.0, 3.0),
            input_box=(-200.0, 200.0),
        )

    # defaults of the tool chain --------------------------------------------------------------------
    def default_lam(self) -> float:
        return -4.0

    def design_spec(self):
        from ..core.specification import Specification

        return Specification(objective=("angle",), bounds={"effort": 1.0})

    def default_horizon(self) -> float:
        return 5.0

    def default_law(self) -> str:
        return "smc"

    def tracking_generator(self):
        """Track theta (state 0, derivative state 1 = the input row) with 0.2 sin(t)."""
        return ChainGenerator(reference=Sinusoid(amplitude=0.2, omega=1.0), n=2, y_index=0, v_index=1)

    def named_metrics(self, res, generic):
        """max_abs_theta (rad), max_force (N), settle_time: the first saved time from which
        |theta - theta_d| stays below 0.01 rad (inf if never)."""
        err = (res.x[:, 0] - res.x_d[:, 0])[:, None]
        return {"max_abs_theta": jnp.max(jnp.abs(res.x[:, 0])),
                "max_force": jnp.max(jnp.abs(res.u[:, 0])),
                "settle_time": reaching_time(res.t, err, 1e-2)}
