"""The effort peak gain's dependence on the dilation of form (c) (docs/METHOD.md section 12).

Example 1 (MassSpring, its default lambda): the design minimizing the effort channel as a
peak (energy-to-peak) channel with the dilation time scale s = 5 and with eq. (33)'s s = 1.
Pendulum (InvertedPendulum, lambda = -4): the same peak design (the default dilations), its
certified form (c) gain against the common-X analysis of the same gains (certify_gains,
form (b)) and the true worst Gramian gains of its pair loops and blended grid. Writes
docs/benchmarks/peak_dilation.json.

    python experiments/peak_dilation.py
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _row(d) -> dict:
    ch = d.certificate.channels["effort"]
    return {"verified": bool(d.verified), "gamma_effort": float(ch.gamma), "worst_pair_effort": float(ch.worst_pair),
            "worst_blend_effort": float(ch.worst_blend), "peak_dilation": d.spec.extra.get("peak_dilation")}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "peak_dilation.json"))
    a = ap.parse_args()
    from tsfm_jax.core.specification import Specification
    from tsfm_jax.plants import InvertedPendulum, MassSpring
    from tsfm_jax.synthesis import certify_gains, design

    t0 = time.perf_counter()
    out: dict = {"date": time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime()),
                 "command": " ".join(["python experiments/peak_dilation.py", *sys.argv[1:]])}
    m = MassSpring()
    out["example1"] = {"lam": m.default_lam(), "dilation": {}}
    for s in (5.0, 1.0):
        d = design(m, m.default_lam(), Specification(objective="effort", peak=("effort",), peak_dilation=s))
        out["example1"]["dilation"][f"{s:g}"] = _row(d)
    p = InvertedPendulum()
    d = design(p, -4.0, Specification(objective="effort", peak=("effort",)))
    c = certify_gains(p, d.K, ("effort",), lam=d.lam, peak=("effort",))
    out["pendulum"] = {"lam": -4.0, "form_c": _row(d),
                       "common_x": {"verified": bool(c.verified), "gamma_effort": float(c.channels["effort"].gamma)}}
    out["seconds"] = time.perf_counter() - t0
    print(json.dumps(out, indent=1))
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
