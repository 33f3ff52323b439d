"""Road profiles for Example 2 (docs/METHOD.md section 9)."""

import jax.numpy as jnp
from jaxtyping import Array, Float


def bump_velocity(
    t: Float[Array, ""], height: float = 0.1, length: float = 2.5, speed: float = 20.0 / 3.6
) -> Float[Array, ""]:
    """d/dt of the single bump zr(t) = (height/2)(1 - cos(2 pi speed t / length)) for
    0 <= t <= length / speed, zero elsewhere. Units: m, m, m/s; returns m/s."""
    omega = 2.0 * jnp.pi * speed / length
    on = (t >= 0.0) & (t <= length / speed)
    return jnp.where(on, 0.5 * height * omega * jnp.sin(omega * t), 0.0)


def bump_height(
    t: Float[Array, ""], height: float = 0.1, length: float = 2.5, speed: float = 20.0 / 3.6
) -> Float[Array, ""]:
    """The bump zr(t) itself (for plots)."""
    omega = 2.0 * jnp.pi * speed / length
    on = (t >= 0.0) & (t <= length / speed)
    return jnp.where(on, 0.5 * height * (1.0 - jnp.cos(omega * t)), 0.0)
