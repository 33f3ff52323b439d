"""Per-case metrics of a SimResult (differentiable; jit/vmap/grad work on them).

Generic (every plant): integrals by the trapezoid rule on the saved grid, peaks over it.
- control_energy = int ||u||^2 dt; u_peak = max_t ||u||_inf; chattering = total variation of
  u, sum_k ||u_{k+1} - u_k||_1 (a chattering index: large when the switch chatters);
- tracking_ise = int ||x - x_d||^2 dt (for non-tracking laws x_d = 0: the regulation ISE);
- reaching_time = the first saved time from which ||sigma|| stays below `sigma_tol` (inf if
  never; Lemma 1); z_rms "q", z_peak "q": RMS and peak |z| of every plant output.
Plant-specific names come from `plant.named_metrics(res, generic)` (e.g. HalfCar:
rms_heave, max_stroke_ratio, ...; MassSpring: ise_X1, final_error; see each plant).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..control import safe_norm
from ..plants import AbstractPlant
from .result import SimResult


def trapezoid(y, t):
    """int y dt over the leading (time) axis of y."""
    dt = jnp.diff(t)
    return jnp.tensordot(dt, 0.5 * (y[1:] + y[:-1]), axes=1)


def reaching_time(t, sigma, tol):
    """First t_k with ||sigma(t_j)|| < tol for all j >= k (inf if none)."""
    below = safe_norm(sigma) < tol
    stays = jnp.flip(jnp.cumprod(jnp.flip(below).astype(jnp.int32)).astype(bool))
    return jnp.where(jnp.any(stays), t[jnp.argmax(stays)], jnp.inf)


def case_metrics(res: SimResult, plant: AbstractPlant, *, sigma_tol: float = 1e-2) -> dict:
    """Metrics of ONE case (see the module docstring)."""
    t, u, z = res.t, res.u, res.z
    e = res.x - res.x_d
    out = {
        "control_energy": trapezoid(jnp.sum(u**2, axis=-1), t),
        "u_peak": jnp.max(jnp.abs(u)),
        "chattering": jnp.sum(jnp.abs(jnp.diff(u, axis=0))),
        "tracking_ise": trapezoid(jnp.sum(e**2, axis=-1), t),
        "reaching_time": reaching_time(t, res.sigma, sigma_tol),
        "z_rms": jnp.sqrt(trapezoid(z**2, t) / (t[-1] - t[0])),
        "z_peak": jnp.max(jnp.abs(z), axis=0),
    }
    extra = plant.named_metrics(res, out)
    clash = set(extra) & set(out)
    if clash:
        raise ValueError(f"plant: named_metrics of {type(plant).__name__} redefines generic metric(s) "
                         f"{sorted(clash)}")
    out.update(extra)
    return out


def metrics(res: SimResult, plant: AbstractPlant, *, sigma_tol: float = 1e-2) -> dict:
    """`case_metrics` of one case, or vmapped over a batch (res with a leading case axis;
    `plant` batched as in the simulation or unbatched)."""
    if res.t.ndim == 1:
        return case_metrics(res, plant, sigma_tol=sigma_tol)
    from .closed_loop import plant_axes

    return jax.vmap(lambda r, p: case_metrics(r, p, sigma_tol=sigma_tol),
                    in_axes=(0, plant_axes(plant)))(res, plant)
