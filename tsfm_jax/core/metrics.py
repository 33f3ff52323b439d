"""Per-case metrics of a SimResult (differentiable; jit/vmap/grad work on them).

Generic (every plant): integrals by the trapezoid rule on the saved grid, peaks over it.
- control_energy = int ||u||^2 dt; u_peak = max_t ||u||_inf; chattering = total variation of
  u, sum_k ||u_{k+1} - u_k||_1 (a chattering index: large when the switch chatters);
- tracking_ise = int ||x - x_d||^2 dt (for non-tracking laws x_d = 0: the regulation ISE);
- reaching_time = the first saved time from which ||sigma|| stays below `sigma_tol` (inf if
  never; Lemma 1); z_rms "q", z_peak "q": RMS and peak |z| of every plant output.
- actuator limits (`AbstractPlant.actuator_limits`): u_peak_commanded "m" = max_t |u_i| of
  the law's command and u_peak_applied "m" = max_t |u_applied_i| of the input the plant
  received (equal without limits, or with saturation off); saturated_fraction = the
  fraction of the horizon with some input at a limit, int 1[at_limit] dt / (t_T - t_0) by
  the trapezoid rule on the saved grid (so a lone saturated saved point counts half an
  interval at either end of it; 0 without limits). Not differentiable in a useful way
  (an indicator): a cost should penalize u_peak_commanded instead.
Plant-specific names come from `plant.named_metrics(res, generic)` (e.g. HalfCar:
rms_heave, max_stroke_ratio, ...; MassSpring: ise_X1, final_error; see each plant).
The batched form over load cases is `tsfm_jax.sim.metrics`.
"""

from __future__ import annotations

import jax.numpy as jnp

from .result import SimResult
from .signals import reaching_time, trapezoid


def case_metrics(res: SimResult, plant, *, sigma_tol: float = 1e-2) -> dict:
    """Metrics of ONE case (see the module docstring); `plant` is the simulated plant (an
    `AbstractPlant`: only its `named_metrics(res, generic)` is called)."""
    t, u, z = res.t, res.u, res.z
    u_app = u if res.u_applied is None else res.u_applied
    hit = jnp.zeros(t.shape, dtype=float) if res.at_limit is None else res.at_limit.astype(float)
    span = t[-1] - t[0]
    e = res.x - res.x_d
    out = {
        "control_energy": trapezoid(jnp.sum(u**2, axis=-1), t),
        "u_peak": jnp.max(jnp.abs(u)),
        "chattering": jnp.sum(jnp.abs(jnp.diff(u, axis=0))),
        "tracking_ise": trapezoid(jnp.sum(e**2, axis=-1), t),
        "reaching_time": reaching_time(t, res.sigma, sigma_tol),
        "z_rms": jnp.sqrt(trapezoid(z**2, t) / (t[-1] - t[0])),
        "z_peak": jnp.max(jnp.abs(z), axis=0),
        "u_peak_commanded": jnp.max(jnp.abs(u), axis=0),
        "u_peak_applied": jnp.max(jnp.abs(u_app), axis=0),
        "saturated_fraction": jnp.where(span > 0, trapezoid(hit, t) / jnp.where(span > 0, span, 1.0),
                                        jnp.mean(hit)),
    }
    extra = plant.named_metrics(res, out)
    clash = set(extra) & set(out)
    if clash:
        raise ValueError(f"plant: named_metrics of {type(plant).__name__} redefines generic metric(s) "
                         f"{sorted(clash)}")
    out.update(extra)
    return out
