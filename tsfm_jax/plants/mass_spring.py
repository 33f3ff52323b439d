"""Example 1: the two-mass spring system (eq. (82); docs/METHOD.md section 8).

States X1 = x1 - x2, X2 = X1', X3 = x2, X4 = X3':

    X1' = X2
    X2' = -(k + ka^2 X1^2) X1 - c X2 + u + g(X) - w
    X3' = X4
    X4' = (k + ka^2 X1^2) X1 + c X2 - (k + ka^2 X3^2) X3 - c X4 - w

g(X) = 0.1 X1 (actuator term), w = 0.01 sin(pi X1) if 0 <= X1 <= 0.1 else 0,
z1 = X1, z2 = X3, and (ours) z3 = u / u_max.

The paper gives neither k, ka, c, the masses nor the sector region. Chosen here, in this
one place, and overridable as constructor arguments:
- unit masses (eq. (82) has none), k = 1 N/m, ka = 1 (with k = 1 the readings
  "-k - ka^2 X1^2" and "-k (1 + a^2 X1^2)" of the garbled print coincide), c = 0.5 N s/m
  (light damping: the passive system is stable but lightly damped, so control matters);
- sector region |X1| <= 1, |X3| <= 1 (ten times the 0.1 m the disturbance acts on), so
  theta1 = X1^2 in [0, 1] and theta2 = X3^2 in [0, 1]: 4 rules;
- initial state X(0) = (0.2, 0, 0.1, 0);
- an effort output z3 = u / u_max with u_max = 5 N (channel "effort"). The paper's channel
  z = (X1, X3) has D = 0, so its H2 problem is cheap control: the infimum is approached
  by unbounded gains (measured with Clarabel at lambda = -10: gamma_z = 0.484 with
  max |K| = 8.1e5 and closed-loop poles down to -1.05e5, a stiff loop no explicit
  integrator can run; docs/READING.md #10). Bounding the effort channel's
  squared H2 norm by 1 makes the design well posed (`design_spec`); with lambda = -10 its
  infimum is 0.5 at u_max = 5 (eigenvalue -10 forces some effort), so 1 leaves room.
"""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..core.reference import example1_generator
from ..core.signals import safe_norm, trapezoid
from ..fuzzy import Channel, Premise, SectorSpec, TSModel, default_rules
from ._base import AbstractPlant, param

#: rule i uses (theta1 vertex, theta2 vertex); 0 = lower bound, 1 = upper bound (the
#: default order of `fuzzy.sector_model`)
RULES = default_rules(2)

CHANNELS = (
    Channel("z", (0, 1), (0,), "z = (X1, X3): the paper's one-channel design"),
    Channel("z1", (0,), (0,), "z1 = X1"),
    Channel("z2", (1,), (0,), "z2 = X3"),
    Channel("effort", (2,), (0,), "z3 = u / u_max: control effort (ours, see module docstring)"),
)


@final
class MassSpring(AbstractPlant):
    """Example 1 plant. Physical parameters are leaves (none uncertain: the premises are
    states); sector bounds are static."""

    k: float | jnp.ndarray = param(1.0, unit="N/m", doc="linear spring stiffness")
    ka: float | jnp.ndarray = param(1.0, unit="(N/m^3)^(1/2)", doc="hardening: stiffness k + ka^2 X1^2")
    c: float | jnp.ndarray = param(0.5, unit="N s/m", doc="damping")
    fault_gain: float | jnp.ndarray = param(0.1, unit="N/m", doc="actuator term g(X) = fault_gain X1")
    w_amplitude: float | jnp.ndarray = param(0.01, unit="N", doc="amplitude of the disturbance w")
    X1_bound: float = eqx.field(static=True, default=1.0)
    X3_bound: float = eqx.field(static=True, default=1.0)
    u_max: float = eqx.field(static=True, default=5.0)

    def check_settings(self):
        if not (self.X1_bound > 0 and self.X3_bound > 0 and self.u_max > 0):
            raise ValueError(f"MassSpring: X1_bound, X3_bound and u_max must be > 0, got "
                             f"{self.X1_bound}, {self.X3_bound}, {self.u_max}")

    # the nonlinear plant ------------------------------------------------------------------
    def _A(self, th1, th2):
        k, ka2, c = self.k, self.ka**2, self.c
        z = jnp.zeros_like(th1 * 1.0)
        s1 = k + ka2 * th1
        s3 = k + ka2 * th2
        return jnp.array([
            [z, z + 1.0, z, z],
            [-s1, z - c, z, z],
            [z, z, z, z + 1.0],
            [s1, z + c, -s3, z - c],
        ])

    @property
    def B1(self):
        return jnp.array([[0.0], [1.0], [0.0], [0.0]])

    @property
    def B2(self):
        return jnp.array([[0.0], [-1.0], [0.0], [-1.0]])

    @property
    def Cz(self):
        return jnp.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])

    def disturbance(self, t, x):
        X1 = x[0]
        active = (X1 >= 0.0) & (X1 <= 0.1)
        return jnp.where(active, self.w_amplitude * jnp.sin(jnp.pi * X1), 0.0)[None]

    def actuator_term(self, x):
        return (self.fault_gain * x[0])[None]

    def vector_field(self, t, x, u):
        A = self._A(x[0] ** 2, x[2] ** 2)
        return A @ x + self.B1 @ (u + self.actuator_term(x)) + self.B2 @ self.disturbance(t, x)

    def outputs(self, x, u):
        return jnp.concatenate([self.Cz @ x, u / self.u_max])

    def design_spec(self):
        from ..core.specification import Specification

        return Specification(objective=("z",), bounds={"effort": 1.0})

    # the T-S model ------------------------------------------------------------------------
    def sector(self) -> SectorSpec:
        """theta1 = X1^2 in [0, X1_bound^2], theta2 = X3^2 in [0, X3_bound^2] (bounds given:
        they are exact), A affine in (theta1, theta2); rules in the default order."""
        return SectorSpec(
            premises=(Premise("X1^2", lambda x, th: x[0] ** 2, (0.0, self.X1_bound**2)),
                      Premise("X3^2", lambda x, th: x[2] ** 2, (0.0, self.X3_bound**2))),
            matrices=lambda z: {"A": self._A(z[0], z[1]), "B1": self.B1, "B2": self.B2,
                                "C": jnp.concatenate([self.Cz, jnp.zeros((1, 4))]),
                                "D": jnp.array([[0.0], [0.0], [1.0 / self.u_max]])},
            n=4,
            region={0: (-self.X1_bound, self.X1_bound), 2: (-self.X3_bound, self.X3_bound)},
            channels=CHANNELS,
            state_names=("X1", "X2", "X3", "X4"),
            input_names=("u",),
            output_names=("z1 = X1", "z2 = X3", "z3 = u / u_max"),
            input_box=(-5.0, 5.0),
        )

    def initial_state(self):
        return jnp.array([0.2, 0.0, 0.1, 0.0])

    # defaults of the tool chain -------------------------------------------------------------
    def default_lam(self) -> float:
        """lambda = -10 (the paper's, eq. (82))."""
        return -10.0

    def default_horizon(self) -> float:
        return 10.0

    def default_law(self) -> str:
        return "tracking"

    def tracking_generator(self):
        """Track X1 with X1_ref(t) = 0.3 sin(0.5 t) (core.example1_generator)."""
        return example1_generator()

    def sample_initial_states(self, rng, n):
        """X(0) scaled entrywise by U(0.5, 1.5) (Example 1 has no uncertain parameter; its
        premises are states)."""
        x0 = np.broadcast_to(np.asarray(self.initial_state(), dtype=float), (n, 4))
        return x0 * rng.uniform(0.5, 1.5, size=x0.shape)

    def signal_info(self, kind):
        """Axis labels with units (eq. (82)'s states, outputs z1, z2 and the effort)."""
        return {
            "x": [("X1 = x1 - x2 [m]", None), ("X2 = X1' [m/s]", None), ("X3 = x2 [m]", None),
                  ("X4 = X3' [m/s]", None)],
            "z": [("z1 = X1 [m]", None), ("z2 = X3 [m]", None), ("z3 = u / u_max", None)],
            "u": [("u [N]", None)],
        }[kind]

    def named_metrics(self, res, generic):
        """ise_X1 = int (X1 - X1_d)^2 dt (the tracked output), final_error = ||x - x_d|| at
        the last saved time."""
        e = res.x - res.x_d
        return {"ise_X1": trapezoid(e[:, 0] ** 2, res.t), "final_error": safe_norm(e[-1])}


def ts_model(**kwargs) -> TSModel:
    """The 4-rule T-S model of Example 1 (keyword arguments go to `MassSpring`)."""
    return MassSpring(**kwargs).ts_model()
