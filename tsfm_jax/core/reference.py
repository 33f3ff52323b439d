"""Reference signals and desired-state generators for output tracking, and THE reference of
Example 1 (one place).

`ChainGenerator` solves eqs. (71)-(72) when the tracked state y has derivative state v
(row y of every A_i is e_v, v an input row): x_d[y] = r, x_d[v] = r', x_d,bottom' = r'',
and the other top components of x_d are integrated beside the plant (Example 1: y = X1,
v = X2). Plants return one from `tracking_generator()`; the tracking law
(`tsfm_jax.control.Tracking`) uses it.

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
import numpy as np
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


class ChainGenerator(eqx.Module):
    """Desired state of eqs. (71)-(72) for a tracked state y with derivative state v.

    n: number of states; y_index: tracked state; v_index: its derivative state, which must
    be the (single) input row; reference: r(t) -> (r, r', r''). aux = x_d at the free
    indices (all but y and v), started at the plant's initial values there.
    """

    reference: Sinusoid
    n: int = eqx.field(static=True)
    y_index: int = eqx.field(static=True, default=0)
    v_index: int = eqx.field(static=True, default=1)

    @property
    def free(self) -> tuple[int, ...]:
        return tuple(i for i in range(self.n) if i not in (self.y_index, self.v_index))

    @property
    def input_rows(self) -> tuple[int, ...]:
        return (self.v_index,)

    def desired(self, t, aux) -> tuple[Float[Array, " n"], Float[Array, " m"]]:
        """(x_d, x_d,bottom') at t."""
        r, dr, ddr = self.reference(t)
        xd = jnp.zeros(self.n, dtype=aux.dtype).at[self.y_index].set(r).at[self.v_index].set(dr)
        xd = xd.at[jnp.array(self.free, dtype=int)].set(aux)
        return xd, jnp.reshape(ddr, (1,))

    def init(self, t0, x0):
        return x0[jnp.array(self.free, dtype=int)]

    def rhs(self, t, aux, A_x: Float[Array, "n n"]):
        xd, _ = self.desired(t, aux)
        return A_x[jnp.array(self.free, dtype=int)] @ xd  # eq. (71), free top rows

    def check(self, model) -> None:
        A, B1 = np.asarray(model.A), np.asarray(model.B1)
        r, n, m = B1.shape
        if n != self.n or m != 1:
            raise ValueError(f"ChainGenerator: needs n={self.n}, m=1; the model has n={n}, m={m}")
        other = [i for i in range(n) if i != self.v_index]
        if np.any(B1[:, other, :] != 0) or np.any(np.abs(B1[:, self.v_index, 0]) == 0):
            raise ValueError(f"ChainGenerator: the input must enter state {self.v_index} only "
                             f"(eq. (68)); B1 rows are {B1[0, :, 0].tolist()}")
        e = np.eye(n)[self.v_index]
        if not np.all(A[:, self.y_index, :] == e):
            raise ValueError(f"ChainGenerator: state {self.v_index} must be the derivative of state "
                             f"{self.y_index} in every rule")


def example1_generator() -> ChainGenerator:
    """Example 1: track X1 (index 0) with the reference of `example1_reference`;
    X2 = X1' is the input row; x_d at (X3, X4) is integrated by eq. (71)."""
    return ChainGenerator(reference=example1_reference(), n=4, y_index=0, v_index=1)
