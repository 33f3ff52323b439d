"""Reference signals for output tracking, and THE reference of Example 1 (one place).

The paper gives no reference for Example 1 (docs/METHOD.md section 8). Chosen here:
    ybar(t) = X1_ref(t) = 0.3 sin(0.5 t)   [m, t in s]
Why: smooth (r, r', r'' continuous, so the practical input eq. (73) is continuous);
|X1| <= 0.3 stays well inside the sector region |X1| <= 1; it passes through
0 <= X1 <= 0.1 where the disturbance w acts; r(0) = 0 while X1(0) = 0.2, so the loop
starts with a tracking error to remove; at 0.5 rad/s (half the undamped natural
frequency of the X3 subsystem, k = 1, unit mass) the internal desired state X3_d of
eqs. (71)-(72) stays around |X3_d| <= 0.5, also inside |X3| <= 1.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


class Sinusoid(eqx.Module):
    """r(t) = offset + amplitude sin(omega t + phase), with r' and r''."""

    amplitude: Float[Array, ""] | float = 0.3
    omega: Float[Array, ""] | float = 0.5
    offset: Float[Array, ""] | float = 0.0
    phase: Float[Array, ""] | float = 0.0

    def __call__(self, t) -> tuple[Array, Array, Array]:
        """(r, r', r'') at t."""
        a, w = self.amplitude, self.omega
        s, c = jnp.sin(w * t + self.phase), jnp.cos(w * t + self.phase)
        return self.offset + a * s, a * w * c, -a * w**2 * s


def example1_reference() -> Sinusoid:
    """The Example 1 reference X1_ref(t) = 0.3 sin(0.5 t) (see the module docstring)."""
    return Sinusoid(amplitude=0.3, omega=0.5)
