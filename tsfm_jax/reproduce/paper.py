"""Every number the paper prints, as printed, with where it comes from.

These are the *paper's claims*, used only to set our results beside them in REPORT.md
and to check the printed gains on our reconstructed model. Nothing here is a result of
this package. The printed K and S of Example 2 come from a garbled PDF layout (16 numbers
each, column breaks lost); `half_car_printed_gains` returns the two plausible readings.
"""

from __future__ import annotations

import numpy as np

#: Example 1 (section IV, after eq. (82)): lambda = -10
EX1_LAM = -10.0
#: squared-H2 level from w to z = (z1, z2), one channel, LMI (51)
EX1_GAMMA_ONE_CHANNEL = 13.4741
#: ref. [30]'s H-infinity level, which the paper then imposes on channel z2 ...
EX1_GAMMA_Z2_FIXED = 2.5891
#: ... and obtains this H2 level on z1 (two channels, one Lyapunov matrix each)
EX1_GAMMA_Z1 = 2.7982

#: Example 2 (after Fig. 19): lambda = -30 and "gamma less than 7.71"
EX2_LAM = -30.0
EX2_GAMMA = 7.71

#: Example 2's printed K^T (x 1e4, 8 x 2) and S^T (x 1e-3, 8 x 2), in PDF text order
_K_TEXT = [-6.1721, 0.4018, -0.0590, -4.3908, -0.8129, -2.6817, -0.3251, -0.8538,
           -0.0178, 0.2999, -0.0044, -1.2200, 0.0958, 1.7968, -0.0286, -2.0014]
_S_TEXT = [0.0424, 0.0061, 0.0091, -0.0134, 0.1220, 0.0228, 0.0007, 0.0036,
           0.0010, -0.0003, -0.0003, -0.0093, -0.0013, 0.0123, -0.0006, -0.0037]

#: the paper's qualitative claims we test (Example 1: Figs. 5-8; Example 2: Figs. 19-20)
CLAIMS = {
    "finite_time_reaching": "the sliding variable reaches 0 in finite time and stays there (Figs. 5, 19)",
    "no_chattering": "chattering is avoided (Fig. 6)",
    "less_effort_than_30": "the control effort is reduced compared with [30] (Fig. 6)",
    "better_ride_than_30": "heave and pitch accelerations track zero better than [30] (Fig. 20)",
}


def half_car_printed_gains() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{reading: (K (2, 8), S (2, 8))} for the two readings of the garbled printout:
    "row_pairs" (the text lists K^T row by row, two numbers per state) and "columns"
    (the text lists the first column of K^T, then the second)."""
    k = np.asarray(_K_TEXT) * 1e4
    s = np.asarray(_S_TEXT) * 1e-3
    return {
        "row_pairs": (k.reshape(8, 2).T, s.reshape(8, 2).T),
        "columns": (k.reshape(2, 8), s.reshape(2, 8)),
    }
