"""python-control views of the design closed loops (independent references in tests).

python-control is imported when `closed_loop_statespace` is first called: importing it
costs about 2.7 s (it parses every docstring at import), which every `tsfm-jax design`
paid before."""

from __future__ import annotations

import numpy as np

from ._system import as_system, check_rule_gains


def closed_loop_statespace(model, K, channel: str, i: int | None = None, j: int | None = None):
    """Frozen pair closed loop (A_i + B1_i K_j, B2_i, C_i + D_i K_j, 0) of `channel` as a
    `control.StateSpace` (PDC, eq. (6), with memberships frozen at rule i for the plant
    and rule j for the gain).

    K "r m n". With i and j given: one StateSpace; with both None: a nested list
    `[i][j]` of all r x r pairs. model: a TSModel, a plant (its ts_model()) or a mapping."""
    import control

    sys = as_system(model)
    K = check_rule_gains(sys, K)
    if channel not in sys.channels:
        raise ValueError(f"channel: no channel named {channel!r}; the model has {tuple(sys.channels)}")
    B2c, Cc, Dc = sys.channel(channel)

    def one(a, b):
        for name, v in (("i", a), ("j", b)):
            if not 0 <= v < sys.r:
                raise ValueError(f"{name}: rule index {v} not in 0..{sys.r - 1}")
        return control.ss(sys.A[a] + sys.B1[a] @ K[b], B2c[a], Cc[a] + Dc[a] @ K[b],
                          np.zeros((Cc.shape[1], B2c.shape[2])))

    if i is None and j is None:
        return [[one(a, b) for b in range(sys.r)] for a in range(sys.r)]
    if i is None or j is None:
        raise ValueError("i, j: give both rule indices or neither")
    return one(int(i), int(j))
