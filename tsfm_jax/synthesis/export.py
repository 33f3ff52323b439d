"""A design's numbers for other tools: .npz, .mat (MATLAB), CSV, or a python-control script.

`export_arrays(design, model)` collects, as NumPy arrays:

- always: `lam`, `K` "r m n" (u = sum_j h_j K_j x, eq. (6)) and `S` "r m n" (the exact
  sliding matrices, S_j B1_j = I, eq. (12));
- with a model (a plant, a `TSModel` or the arrays of a model file): the rule matrices `A`
  "r n n", `B1` "r n m", `B2` "r n p", `C` "r q n", `D` "r q m" (eq. (3)) and the channels
  (`channel_names`; `z_rows_<name>`, `w_cols_<name>`: the rows of z and the columns of w of
  each, eq. (43));
- with a plant (it knows its premises): what evaluates the memberships h(x) (eqs. (4)-(5)):
  `premise_names` "p", the premise bounds `premise_lo`, `premise_hi` "p" and the vertex table
  `rules` "r p" (0: rule i takes premise k at its lower bound, 1: at its upper one), so that
  W_k0 = (hi_k - z_k) / (hi_k - lo_k), W_k1 = 1 - W_k0 and h_i = prod_k W_k,rules[i,k]; and
  reference values to test a re-implementation against: `check_x` "N n" (states drawn in the
  region), `check_z` "N p" (the premises there, at the plant's parameters), `check_h` "N r"
  and `check_u` "N m" (the PDC command). The premise functions z_k = phi_k(x, theta) are the
  plant's Python code (`plant.sector().premises`); only their names travel.

`export_design(design, path, to=..., model=...)` writes them as "npz" (numpy.savez), "mat"
(scipy.io.savemat; 3-D arrays with the rule index last, so that K(:,:,j) is K_j in MATLAB),
"csv" (a folder, one file per array) or "python-control" (a Python file with the data that
builds `control.ss` objects of the rule closed loops and evaluates h and u in NumPy).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._io import atomic_open, save_npz_atomic, write_text
from ._system import as_system, check_rule_gains

#: the formats of `export_design`
FORMATS: tuple[str, ...] = ("npz", "mat", "csv", "python-control")

#: the rule matrices, in the order of eq. (3)
MODEL_KEYS: tuple[str, ...] = ("A", "B1", "B2", "C", "D")


def _gains(design) -> tuple[float, np.ndarray, np.ndarray]:
    try:
        lam, K, S = design.lam, design.K, design.S
    except AttributeError:
        raise ValueError(f"design: expected a Design (with lam, K, S), got {type(design).__name__}") from None
    K, S = np.asarray(K, dtype=float), np.asarray(S, dtype=float)
    if K.ndim != 3 or S.shape != K.shape:
        raise ValueError(f"design: K and S must be (r, m, n) arrays of one shape, got {K.shape} and {S.shape}")
    return float(lam), K, S


def _premise_arrays(plant, K: np.ndarray, n_check: int, seed: int) -> dict[str, np.ndarray]:
    """The memberships' data of `plant` and reference values at `n_check` states of its region."""
    import jax
    import jax.numpy as jnp

    sm = plant.sector_model()
    spec, theta = sm.spec, plant.theta()
    n = K.shape[2]
    rng = np.random.default_rng(seed)
    x = rng.uniform(*spec.free_box, size=(n_check, n))
    for i, (lo, hi) in spec.region.items():
        x[:, i] = rng.uniform(lo, hi, size=n_check)
    z = np.asarray(jax.vmap(lambda xi: sm.premises(xi, theta))(jnp.asarray(x))).reshape(n_check, sm.p)
    h = np.asarray(jax.vmap(plant.memberships)(jnp.asarray(x)))
    u = np.einsum("bj,jmn,bn->bm", h, K, x)
    return {"premise_names": np.array([b.name for b in sm.bounds], dtype=str),
            "premise_lo": np.array([b.lo for b in sm.bounds], dtype=float),
            "premise_hi": np.array([b.hi for b in sm.bounds], dtype=float),
            "rules": np.asarray(sm.rules, dtype=int).reshape(K.shape[0], sm.p),
            "check_x": x, "check_z": z, "check_h": h, "check_u": u}


def export_arrays(design, model=None, *, n_check: int = 8, seed: int = 0) -> dict[str, np.ndarray]:
    """The arrays of the module docstring. design: a `Design` (or any record with lam, K,
    S); model: None, a plant (rule matrices and memberships), a `TSModel` or a mapping of
    model arrays (rule matrices only); its rules, states and inputs must be those of K.
    n_check, seed: the number of reference states drawn in the plant's region, and the seed."""
    lam, K, S = _gains(design)
    if not (isinstance(n_check, int) and n_check >= 1):
        raise ValueError(f"n_check: must be an integer >= 1, got {n_check!r}")
    out: dict[str, np.ndarray] = {"lam": np.array(lam), "K": K, "S": S}
    if model is None:
        return out
    sys = as_system(model)
    check_rule_gains(sys, K, "design")
    out.update({k: np.asarray(getattr(sys, k), dtype=float) for k in MODEL_KEYS})
    out["channel_names"] = np.array(list(sys.channels), dtype=str)
    for name, (rows, cols) in sys.channels.items():
        out[f"z_rows_{name}"] = np.array(rows, dtype=int)
        out[f"w_cols_{name}"] = np.array(cols, dtype=int)
    if hasattr(model, "sector_model"):  # a plant: its premises give the memberships
        out.update(_premise_arrays(model, K, n_check, seed))
    return out


def _write_mat(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    from scipy.io import savemat

    mat = {}
    for k, v in arrays.items():
        if v.dtype.kind == "U":
            mat[k] = np.array(list(v), dtype=object)  # a cell array of strings
        elif v.ndim == 3:
            mat[k] = np.moveaxis(v, 0, -1)  # (r, a, b) -> (a, b, r): K(:,:,j) is K_j
        else:
            mat[k] = v
    with atomic_open(path, "wb") as f:
        savemat(f, mat, oned_as="row")


def _write_csv(folder: Path, arrays: Mapping[str, np.ndarray]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for k, v in arrays.items():
        p = folder / f"{k}.csv"
        if v.dtype.kind == "U":
            write_text(p, "".join(f"{s}\n" for s in v))
        else:
            head = f"{k} shape {tuple(v.shape)}"
            if v.ndim == 3:
                a = v.shape[1]
                rows = "row j" if a == 1 else f"rows {a}*j to {a}*j+{a - 1}"
                head += f"; {k}_j is {rows} (j = 0..{v.shape[0] - 1}; reshape to {tuple(v.shape)})"
            flat = v.reshape(-1, v.shape[-1]) if v.ndim >= 2 else v.reshape(1, -1)
            fmt = "%d" if v.dtype.kind in "iub" else "%.17g"
            with atomic_open(p, "w") as f:
                np.savetxt(f, flat, delimiter=",", fmt=fmt, header=head)
        files.append(p)
    return files


_SCRIPT = '''"""{title}

Written by tsfm_jax.synthesis.export (`tsfm-jax export --to python-control`). DATA holds the
arrays of docs/recipes.md#export-a-design; NumPy needs nothing else, python-control only for
`closed_loops`.

    lam, K, S         the sliding pole, the PDC gains K_j (u = sum_j h_j K_j x), the surfaces S_j
    A, B1, B2, C, D   the rule matrices (x' = A x + B1 u + B2 w, z = C x + D u)
    memberships(z)    h "r" from the premise values z "p" (eqs. (4)-(5))
    pdc(x, z)         u = sum_j h_j(z) K_j x
    closed_loops(ch)  [i][j]: control.ss(A_i + B1_i K_j, B2_i, C_i + D_i K_j, 0) of channel ch
"""

import json

import numpy as np

DATA = json.loads({data!r})
ARRAYS = {{k: np.asarray(v) for k, v in DATA.items()}}
lam, K, S = float(DATA["lam"]), ARRAYS["K"], ARRAYS["S"]
A, B1, B2, C, D = (ARRAYS.get(k) for k in ("A", "B1", "B2", "C", "D"))


def memberships(z):
    lo, hi, rules = ARRAYS["premise_lo"], ARRAYS["premise_hi"], ARRAYS["rules"]
    w_lo = (hi - np.asarray(z, dtype=float)) / (hi - lo)
    W = np.stack([w_lo, 1.0 - w_lo])  # W[v, k]: premise k's weight of its lower (v=0) or upper (v=1) bound
    h = np.prod(W[rules, np.arange(rules.shape[1])], axis=1)
    return h / h.sum()


def pdc(x, z):
    return np.tensordot(memberships(z), K, axes=1) @ np.asarray(x, dtype=float)


def closed_loops(channel=None):
    import control

    if A is None:
        raise ValueError("closed_loops: this export has no rule matrices (export with a plant or model)")
    ch = channel if channel is not None else str(DATA["channel_names"][0])
    rows, cols = ARRAYS["z_rows_" + ch], ARRAYS["w_cols_" + ch]
    r = K.shape[0]
    return [[control.ss(A[i] + B1[i] @ K[j], B2[i][:, cols], C[i][rows] + D[i][rows] @ K[j],
                        np.zeros((len(rows), len(cols)))) for j in range(r)] for i in range(r)]
'''


def _write_script(path: Path, arrays: Mapping[str, np.ndarray], title: str) -> None:
    from .._io import jsonable

    data = json.dumps({k: jsonable(v) for k, v in arrays.items()}, allow_nan=False, separators=(",", ":"))
    write_text(path, _SCRIPT.format(title=title, data=data))


def default_path(design_path, to: str) -> Path:
    """Where `tsfm-jax export` writes by default: beside the design file, design.npz,
    design.mat, design_csv/ or design_control.py."""
    p = Path(design_path)
    return {"npz": p.with_suffix(".npz"), "mat": p.with_suffix(".mat"),
            "csv": p.with_name(p.stem + "_csv"), "python-control": p.with_name(p.stem + "_control.py")}[to]


def export_design(design, path, *, to: str, model=None, n_check: int = 8, seed: int = 0) -> list[Path]:
    """Write `export_arrays(design, model, n_check=, seed=)` to `path` in the format `to`
    (one of `FORMATS`; "csv": `path` is a folder). Returns the files written. The
    python-control script needs the rule matrices: give a model."""
    if to not in FORMATS:
        raise ValueError(f"to: must be one of {FORMATS}, got {to!r}")
    if to == "python-control" and model is None:
        raise ValueError("model: the python-control export builds the rule closed loops; give the plant or model "
                         "the design was made for")
    arrays = export_arrays(design, model, n_check=n_check, seed=seed)
    path = Path(path)
    if to == "npz":
        save_npz_atomic(path, arrays)
    elif to == "mat":
        _write_mat(path, arrays)
    elif to == "csv":
        return _write_csv(path, arrays)
    else:
        _write_script(path, arrays, f"The design with lam = {float(arrays['lam'])!r}, exported for python-control.")
    return [path]
