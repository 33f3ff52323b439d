"""Sector nonlinearity and product inference (docs/METHOD.md section 1, eqs. (1)-(5))."""

import jax.numpy as jnp
from jaxtyping import Array, Float, Int


def sector_weights(
    theta: Float[Array, "*b"], lo: float, hi: float
) -> Float[Array, "*b 2"]:
    """Exact sector decomposition theta = W_lo * lo + W_hi * hi on [lo, hi].

    Returns the stacked weights `(W_lo, W_hi)` with W_lo = (hi - theta)/(hi - lo) and
    W_hi = 1 - W_lo. Outside [lo, hi] the weights leave [0, 1]; they are NOT clipped here
    (the T-S model is then not a convex blend, and callers flag it; see `in_sector`).
    """
    if not hi > lo:
        raise ValueError(f"sector bounds: need hi > lo, got lo={lo}, hi={hi}")
    w_lo = (hi - theta) / (hi - lo)
    return jnp.stack([w_lo, 1.0 - w_lo], axis=-1)


def normalized_memberships(
    weights: Float[Array, "g 2"], rules: Int[Array, "r g"]
) -> Float[Array, " r"]:
    """Product inference and normalization (eqs. (4)-(5)).

    `weights[j]` holds the two sector weights of premise j; `rules[i, j]` in {0, 1} says
    which of them rule i uses (0: the lower bound, 1: the upper bound). Returns
    h_i = prod_j F_{j,i} / sum_k prod_j F_{j,k}. For sector weights the denominator is 1
    inside the region; it is kept so that other membership shapes work too.
    """
    g = weights.shape[0]
    picked = weights[jnp.arange(g)[None, :], rules]  # (r, g)
    w = jnp.prod(picked, axis=1)
    return w / jnp.sum(w)
