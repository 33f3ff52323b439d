"""Example 2: the half-car active suspension (eqs. (83)-(84); docs/METHOD.md section 9).

States: x1, x2 front/rear suspension deflection; x3, x4 front/rear tire deflection;
x5, x6 front/rear body vertical velocity; x7, x8 front/rear wheel vertical velocity.
w = (zrf', zrr'), u = (uf, ur). With a1 = 1/ms + l1^2/I, a2 = 1/ms - l1 l2/I,
a3 = 1/ms + l2^2/I:

    x1' = x5 - x7                x2' = x6 - x8
    x3' = x7 - zrf'              x4' = x8 - zrr'
    x5' = a1 Ff + a2 Fr          x6' = a2 Ff + a3 Fr
    x7' = (-Ff - ktf x3)/muf     x8' = (-Fr - ktr x4)/mur
    Ff = -ksf x1 - csf (x5 - x7) + uf,   Fr = -ksr x2 - csr (x6 - x8) + ur

(each row equals the notes' expanded form). Outputs z, in this order:
0 heave acceleration (Ff + Fr)/ms, 1 pitch acceleration (-l1 Ff + l2 Fr)/I  -> channel "ride";
2, 3 strokes x1/smax, x2/smax; 4, 5 tire loads ktf x3/Fsf, ktr x4/Fsr; 6, 7 forces uf/umax,
ur/umax -> channel "constraint" (each |.| <= 1 is the constraint of ref. [30]).

Table 1 is missing from the paper; the values are ref. [30]'s (docs/METHOD.md section 9).
Chosen here (the paper is silent): the force limit umax = 2000 N; the static wheel
loads Fsf = (ms0 l2/(l1+l2) + muf0) g0, Fsr = (ms0 l1/(l1+l2) + mur0) g0 at the NOMINAL
masses in the design channel (a fixed normalization; metrics use the true masses);
actuator term g(x) = (0.5 x1, 0.5 x1) as printed in the paper. force_limit (default None: no
actuator limit, the paper's setting): both forces limited to |u| <= force_limit N in the
simulation (`actuator_limits()`); it is not force_max, the scale of the constraint channel.

T-S model (built by `fuzzy.sector_model` from `sector()`): premises mu = (1/ms, 1/muf,
1/mur); A(mu), B1(mu), D(mu) are affine in each premise, so the 8 vertex rules are exact
on the whole mass box. Rule order is the
paper's: M1N1O1, M1N2O1, M2N1O1, M2N2O1, M2N2O2, M2N1O2, M1N2O2, M1N1O2, where index 1
is the vertex with the upper value of the premise (the LIGHT mass: M1 = (1/ms -
1/759)/(1/621 - 1/759)) and index 2 the lower one.
"""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..core.costs import HalfCarCost
from ..fuzzy import Channel, Premise, SectorSpec, TSModel
from ._base import AbstractPlant, param
from .road import bump_velocity

#: the paper's rule order; entry 1 = upper premise value (light mass), 0 = lower value
_PAPER_ORDER = ("M1N1O1", "M1N2O1", "M2N1O1", "M2N2O1", "M2N2O2", "M2N1O2", "M1N2O2", "M1N1O2")
RULES = np.array([[1 if s[k] == "1" else 0 for k in (1, 3, 5)] for s in _PAPER_ORDER])

GRAVITY = 9.81

CHANNELS = (
    Channel("ride", (0, 1), (0, 1), "heave and pitch acceleration (m/s^2, rad/s^2)"),
    Channel("constraint", (2, 3, 4, 5, 6, 7), (0, 1),
            "strokes / 0.1 m, tire loads / static loads, forces / 2000 N"),
)


@final
class HalfCar(AbstractPlant):
    """Example 2 plant. Masses and stiffnesses are leaves (vmap over load cases); the three
    masses are the uncertain parameters (eq. (84))."""

    ms: float | jnp.ndarray = param(690.0, box=(621.0, 759.0), unit="kg", doc="sprung (body) mass")
    muf: float | jnp.ndarray = param(40.0, box=(39.6, 40.4), unit="kg", doc="front unsprung mass")
    mur: float | jnp.ndarray = param(45.0, box=(44.55, 45.45), unit="kg", doc="rear unsprung mass")
    inertia: float | jnp.ndarray = param(1222.0, unit="kg m^2", doc="body pitch inertia I")
    ksf: float | jnp.ndarray = param(18000.0, unit="N/m", doc="front suspension stiffness")
    ksr: float | jnp.ndarray = param(22000.0, unit="N/m", doc="rear suspension stiffness")
    ktf: float | jnp.ndarray = param(200000.0, unit="N/m", doc="front tire stiffness")
    ktr: float | jnp.ndarray = param(200000.0, unit="N/m", doc="rear tire stiffness")
    csf: float | jnp.ndarray = param(1000.0, unit="N s/m", doc="front suspension damping")
    csr: float | jnp.ndarray = param(1000.0, unit="N s/m", doc="rear suspension damping")
    l1: float | jnp.ndarray = param(1.3, unit="m", doc="front axle to centre of mass")
    l2: float | jnp.ndarray = param(1.5, unit="m", doc="rear axle to centre of mass")
    fault_gain: float | jnp.ndarray = param(0.5, unit="N/m", doc="actuator term g(x) = fault_gain (x1, x1)")
    bump_height: float | jnp.ndarray = param(0.1, unit="m", doc="height of the road bump")
    bump_length: float | jnp.ndarray = param(2.5, unit="m", doc="length of the road bump")
    speed: float | jnp.ndarray = param(20.0 / 3.6, unit="m/s", doc="vehicle speed")
    stroke_max: float = eqx.field(static=True, default=0.1)
    force_max: float = eqx.field(static=True, default=2000.0)
    force_limit: float | None = eqx.field(static=True, default=None)

    def check_settings(self):
        if self.force_limit is not None and not float(self.force_limit) > 0:  # NaN fails too
            raise ValueError(f"HalfCar: force_limit must be > 0 (N) or None, got {self.force_limit}")

    # matrices as functions of the premises (1/ms, 1/muf, 1/mur) -----------------------------
    def _matrices(self, ims, imuf, imur):
        I, l1, l2 = self.inertia, self.l1, self.l2
        ksf, ksr, ktf, ktr, csf, csr = self.ksf, self.ksr, self.ktf, self.ktr, self.csf, self.csr
        a1 = ims + l1**2 / I
        a2 = ims - l1 * l2 / I
        a3 = ims + l2**2 / I
        # forces in terms of x: Ff = kf . x + uf, Fr = kr . x + ur
        kf = jnp.array([-ksf, 0.0, 0.0, 0.0, -csf, 0.0, csf, 0.0])
        kr = jnp.array([0.0, -ksr, 0.0, 0.0, 0.0, -csr, 0.0, csr])
        e = jnp.eye(8)
        A = jnp.stack([
            e[4] - e[6],
            e[5] - e[7],
            e[6],
            e[7],
            a1 * kf + a2 * kr,
            a2 * kf + a3 * kr,
            (-kf - ktf * e[2]) * imuf,
            (-kr - ktr * e[3]) * imur,
        ])
        B1 = jnp.array([
            [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0],
            [a1, a2], [a2, a3], [-imuf, 0.0], [0.0, -imur],
        ])
        B1 = B1 * jnp.ones_like(ims * 1.0)
        B2 = jnp.zeros((8, 2)).at[2, 0].set(-1.0).at[3, 1].set(-1.0)
        ms0, muf0, mur0 = (p.nominal for p in self.parameters())
        fsf = (ms0 * l2 / (l1 + l2) + muf0) * GRAVITY
        fsr = (ms0 * l1 / (l1 + l2) + mur0) * GRAVITY
        C = jnp.stack([
            (kf + kr) * ims,
            (-l1 * kf + l2 * kr) / I,
            e[0] / self.stroke_max,
            e[1] / self.stroke_max,
            ktf * e[2] / fsf,
            ktr * e[3] / fsr,
            jnp.zeros(8),
            jnp.zeros(8),
        ])
        D = jnp.array([
            [ims, ims],
            [-l1 / I, l2 / I],
            [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0],
            [1.0 / self.force_max, 0.0],
            [0.0, 1.0 / self.force_max],
        ]) * jnp.ones_like(ims * 1.0)
        return A, B1, B2, C, D

    def _true(self):
        return self._matrices(1.0 / self.ms, 1.0 / self.muf, 1.0 / self.mur)

    # the nonlinear plant --------------------------------------------------------------------
    def road_velocity(self, t):
        """(zrf', zrr'): one bump, the rear wheel delayed by (l1 + l2)/V."""
        kw = dict(height=self.bump_height, length=self.bump_length, speed=self.speed)
        delay = (self.l1 + self.l2) / self.speed
        return jnp.stack([bump_velocity(t, **kw), bump_velocity(t - delay, **kw)])

    def disturbance(self, t, x):
        return self.road_velocity(t)

    def actuator_limits(self):
        """|uf|, |ur| <= force_limit N, or None (no limit, the default)."""
        if self.force_limit is None:
            return None
        f = float(self.force_limit)
        return np.full(2, -f), np.full(2, f)

    def actuator_term(self, x):
        return self.fault_gain * jnp.stack([x[0], x[0]])

    def vector_field(self, t, x, u):
        return self.simulation_field()(t, x, u)

    def simulation_field(self) -> HalfCarField:
        """`vector_field` with the true-mass matrices built once (the simulator calls this
        once per case, outside the ODE, and integrates the returned field)."""
        A, B1, B2, _, _ = self._true()
        t = lambda M: jnp.swapaxes(M, -1, -2)  # noqa: E731
        return HalfCarField(AT=t(A), B1T=t(B1), B2T=t(B2), plant=self)

    def outputs(self, x, u):
        """z at the true masses; the tire-load rows use the true static loads."""
        _, _, _, C, D = self._true()
        z = C @ x + D @ u
        ms0, muf0, mur0 = (p.nominal for p in self.parameters())
        l1, l2 = self.l1, self.l2
        scale_f = (ms0 * l2 / (l1 + l2) + muf0) / (self.ms * l2 / (l1 + l2) + self.muf)
        scale_r = (ms0 * l1 / (l1 + l2) + mur0) / (self.ms * l1 / (l1 + l2) + self.mur)
        return z.at[4].multiply(scale_f).at[5].multiply(scale_r)

    # the T-S model ----------------------------------------------------------------------------
    def _premise_bounds(self):
        """(1/hi, 1/lo) of each mass box (ms, muf, mur)."""
        return tuple((1.0 / hi, 1.0 / lo) for lo, hi in (p.box for p in self.parameters()))

    def sector(self) -> SectorSpec:
        """Premises 1/ms, 1/muf, 1/mur (bounds given: exact, from the mass boxes); the
        matrices are affine in each, so 8 rules, in the paper's order (RULES)."""
        b = self._premise_bounds()
        return SectorSpec(
            premises=(Premise("1/ms", lambda x, th: 1.0 / th["ms"], b[0]),
                      Premise("1/muf", lambda x, th: 1.0 / th["muf"], b[1]),
                      Premise("1/mur", lambda x, th: 1.0 / th["mur"], b[2])),
            matrices=lambda z: dict(zip(("A", "B1", "B2", "C", "D"), self._matrices(z[0], z[1], z[2]),
                                        strict=True)),
            n=8,
            rules=RULES,
            channels=CHANNELS,
            state_names=("x1 front stroke", "x2 rear stroke", "x3 front tire", "x4 rear tire",
                         "x5 front body vel", "x6 rear body vel", "x7 front wheel vel",
                         "x8 rear wheel vel"),
            input_names=("uf front force", "ur rear force"),
            output_names=("heave acc", "pitch acc", "front stroke ratio", "rear stroke ratio",
                          "front tire load ratio", "rear tire load ratio",
                          "front force ratio", "rear force ratio"),
            free_box=(-0.05, 0.05),
            input_box=(-300.0, 300.0),
        )

    def initial_state(self):
        return jnp.zeros(8)

    # defaults of the tool chain -----------------------------------------------------------------
    def default_lam(self) -> float:
        """lambda = -30 (the paper's, Example 2)."""
        return -30.0

    def default_horizon(self) -> float:
        """3 s: the bump lasts 0.45 s; the body settles well within 3 s."""
        return 3.0

    def default_law(self) -> str:
        return "smc"

    def signal_info(self, kind):
        """Axis labels with units; the strokes and forces carry their limits."""
        return {
            "x": [("x1 front stroke [m]", self.stroke_max), ("x2 rear stroke [m]", self.stroke_max),
                  ("x3 front tire defl. [m]", None), ("x4 rear tire defl. [m]", None),
                  ("x5 front body vel. [m/s]", None), ("x6 rear body vel. [m/s]", None),
                  ("x7 front wheel vel. [m/s]", None), ("x8 rear wheel vel. [m/s]", None)],
            "z": [("heave acc. [m/s²]", None), ("pitch acc. [rad/s²]", None),
                  ("front stroke / 0.1 m", 1.0), ("rear stroke / 0.1 m", 1.0),
                  ("front tire load / static", 1.0), ("rear tire load / static", 1.0),
                  ("uf / 2000 N", 1.0), ("ur / 2000 N", 1.0)],
            "u": [("uf [N]", self.force_max), ("ur [N]", self.force_max)],
        }[kind]

    def named_metrics(self, res, generic):
        """rms_heave, peak_heave (m/s^2), rms_pitch, peak_pitch (rad/s^2) from outputs 0, 1;
        max_stroke_ratio = max |x1, x2| / stroke_max, max_tire_load_ratio = max dynamic tire
        load / static load, max_force_ratio = max |u| / force_max (each <= 1 is ref. [30]'s
        constraint)."""
        zr, zp = generic["z_rms"], generic["z_peak"]
        return dict(rms_heave=zr[0], peak_heave=zp[0], rms_pitch=zr[1], peak_pitch=zp[1],
                    max_stroke_ratio=jnp.max(zp[2:4]), max_tire_load_ratio=jnp.max(zp[4:6]),
                    max_force_ratio=jnp.max(jnp.abs(res.u)) / self.force_max)

    def default_cost(self, law):
        """HalfCarCost (normalized RMS accelerations + constraint-ratio penalties)."""
        return HalfCarCost()


class HalfCarField(eqx.Module):
    """x' = A x + B1 (u + g(x)) + B2 w(t) with A, B1, B2 the true-mass matrices of `plant`.

    Built once per case by `HalfCar.simulation_field`, so the ODE step does not rebuild the
    matrices; the transposes are stored (x @ A^T: the faster layout of the batched dot on
    CPU, measured)."""

    AT: jnp.ndarray
    B1T: jnp.ndarray
    B2T: jnp.ndarray
    plant: HalfCar

    def __call__(self, t, x, u):
        p = self.plant
        return x @ self.AT + (u + p.actuator_term(x)) @ self.B1T + p.disturbance(t, x) @ self.B2T


def ts_model(**kwargs) -> TSModel:
    """The 8-rule T-S model of Example 2 (keyword arguments go to `HalfCar`)."""
    return HalfCar(**kwargs).ts_model()
