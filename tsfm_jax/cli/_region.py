"""The region of validity on the command line (`tsfm-jax design`; docs/METHOD.md section 15):
`--initial-box` also certifies, by default, that trajectories from the box stay inside the
sector region of a plant with state premises; `--disturbance` gives the disturbance size
(`energy=W`: ||w||_2 <= W, `peak=W`: |w(t)| <= W, a bare W: energy); `--no-region` opts
out. Every check here runs before any solve (UserError: one line, exit 2)."""

from __future__ import annotations

from ._common import UserError


def add_region_args(p) -> None:
    p.add_argument("--disturbance", default=None, metavar="energy=W|peak=W",
                   help="the disturbance size of the region-of-validity certificate: energy=W (||w||_2 <= W), "
                        "peak=W (|w(t)| <= W at every t) or W (energy) (default: w = 0)")
    p.add_argument("--no-region", dest="no_region", action="store_true",
                   help="do not certify the region of validity (by default --initial-box and --disturbance "
                        "certify it for a plant whose premises read the state)")


def _has_state_premises(plant) -> bool:
    from ..synthesis.region import region_faces

    try:
        region_faces(plant)
    except ValueError:
        return False
    return True


def region_request(args, plant, initial_set):
    """The `RegionRequest` of the command line, or None (none asked, opted out, or a plant
    without state premises and no explicit --disturbance)."""
    from ..core.initial_set import InitialSet
    from ..core.region import Disturbance, RegionRequest
    from ..synthesis.region import region_faces, set_outside

    dist = None
    if args.disturbance is not None:
        if args.no_region:
            raise UserError("--disturbance: given with --no-region (the size is that of the region certificate)")
        try:
            dist = Disturbance.parse(args.disturbance, "--disturbance")
        except ValueError as e:
            raise UserError(str(e)) from None
    if args.no_region or (initial_set is None and dist is None):
        return None
    if plant is None:
        if dist is not None:
            raise UserError("--disturbance: a model file declares no sector region; the region certificate needs a "
                            "plant with state premises")
        return None
    if dist is None and not _has_state_premises(plant):
        return None  # --initial-box for the input bound only: this plant needs no region certificate
    try:
        faces = region_faces(plant)
    except ValueError as e:
        raise UserError(f"--disturbance: {str(e).removeprefix('region: ')}") from None
    if initial_set is None:
        hook = plant.initial_set()
        initial_set = hook if hook is not None else InitialSet.box([0.0] * faces.n, [0.0] * faces.n)
    why = set_outside(initial_set, faces)
    if why is not None:
        raise UserError(f"--initial-box: not inside the region: {why}")
    return RegionRequest(initial_set=initial_set, disturbance=dist)


def with_largest(d, plant):
    """The design with its region record's largest certified scale of the initial set and
    largest disturbance size (bisections of the fixed-gain analysis, synthesis/region.py)."""
    import dataclasses

    from ..synthesis.region import certify_region

    rc = d.certificate.region
    if rc is None:
        return d
    req = d.spec.region
    full = certify_region(plant, d.K, req)
    rc = dataclasses.replace(rc, largest_scale=full.largest_scale, largest_disturbance=full.largest_disturbance)
    return d.replace(certificate=dataclasses.replace(d.certificate, region=rc))


def region_lines(d) -> list[str]:
    rc = d.certificate.region
    if rc is None:
        return []
    iset = rc.initial_set
    where = (" x ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in zip(iset.box_lo, iset.box_hi, strict=True))
             if iset.box_lo is not None else f"{iset.kind} set")
    w = "w = 0" if rc.disturbance is None else str(rc.disturbance)
    out = [f"  region of validity: {'certified' if rc.verified else 'NOT certified'}: from the initial box {where} "
           f"with {w}, every trajectory stays in the invariant ellipsoid x' X^-1 x <= 1 inside the region "
           f"(face ratios " + ", ".join(f"{n} {r:.4g}" for n, r in zip(rc.faces.names, rc.face_ratios, strict=True))
           + ")"]
    if rc.largest_scale is not None:
        out.append(f"    largest certified initial box: {rc.largest_scale:.4g} x the declared one"
                   + ("" if rc.largest_disturbance is None else
                      f"; largest certified disturbance from the declared box: {rc.largest_disturbance:.4g} "
                      f"({rc.disturbance.kind})"))
    return out


def certified_starts(design_path, plant, x0, n: int):
    """Per case, whether its initial state lies in the certified initial set of the design
    file's region certificate (sim/region.inside_certified; the certificate is for the PDC
    law of the design's gains, under its disturbance size); None when the file has none."""
    import json
    from pathlib import Path

    import numpy as np

    from ..sim.region import inside_certified
    from ..synthesis.region import RegionCertificate

    try:
        doc = json.loads(Path(design_path).read_bytes())
        rc = RegionCertificate.from_dict((doc.get("certificate") or {}).get("region"))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if rc is None:
        return None
    x = np.asarray(plant.initial_state(), dtype=float)[None] if x0 is None else np.asarray(x0, dtype=float)
    x = np.broadcast_to(x, (n, x.shape[-1]))
    if x.shape[1] != rc.X.shape[0]:
        return None
    return [bool(v) for v in inside_certified(rc, x)]


def certified_note(flags) -> str:
    if flags is None:
        return ""
    return f", {sum(flags)} of {len(flags)} start inside the certified set"
