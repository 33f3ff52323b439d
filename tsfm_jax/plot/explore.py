"""Interactive exploration in a notebook: sliders for lambda and the plant's load
parameters. Lambda re-solves ONE compiled design problem (`DesignProblem`, DPP: no
recompilation; solved lambdas are cached); the load sliders move a batch of simulated cases.

    ex = Explorer(HalfCar(), designs=design_sweep(...))   # reuses a sweep's designs
    ui = ex.widget()            # ipywidgets sliders, or None without ipywidgets
    fig = ex.update(-10.0, ms=700.0)                       # the same figure, by hand
    fig = ex.compare([-5.0, -30.0])                        # the static fallback

The batch at a slider position: `cases` load cases drawn uniformly in a small box (a
fraction `spread` of each parameter's range, clipped to the range) around the chosen
values, simulated with the sliding-mode law of the current design (`law`: a kind name for
`control.make_law`, default "smc" = eq. (24) with the boundary layer of width 0.01, the law of
the CLI and `reproduce`; or a function design -> law; the controller knows the true
masses), drawn as median, band and worst case (`plot.batch`). A plant without
uncertain parameters (`param(..., box=...)` fields) gets the lambda slider only, and its batch is
a set of initial states around `initial_state()`.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from .time import batch as _batch, time_panels


class Explorer:
    """lambda and load-parameter exploration of one plant (see module docstring).

    plant: a plant with `ts_model()` and `design_spec()`. designs: Designs already solved
    on the same specification (e.g. a `design_sweep`), put in the cache. problem: a
    DesignProblem to re-solve (built here if None). signals: what `update` draws
    ((kind, index) pairs, as `plot.batch`). t1, n_save: the simulation horizon and grid.
    law: the simulated law, a kind name ("smc": `SlidingMode.from_design(d)`, eq. (24)) or
    a function design -> law (e.g. `lambda d: SlidingMode.from_design(d, mixing=Blended())`).
    """

    def __init__(self, plant, *, designs: Sequence = (), problem=None, spec=None,
                 cases: int = 16, spread: float = 0.05, seed: int = 0, t1: float = 3.0, n_save: int = 301,
                 signals: Sequence[tuple[str, int]] | None = None, lam_range: tuple[float, float] = (-60.0, -2.0),
                 law="smc"):
        from ..control import LAWS
        from ..sim.sweep import parameter_boxes
        from ..synthesis import Design, DesignProblem

        if not callable(law) and law not in LAWS:
            raise ValueError(f"law: must be one of {tuple(LAWS)} or a function design -> law, got {law!r}")
        if int(cases) < 1:
            raise ValueError(f"cases: must be >= 1, got {cases}")
        if not 0.0 <= float(spread) <= 1.0:
            raise ValueError(f"spread: must be in [0, 1], got {spread}")
        lo, hi = (float(v) for v in lam_range)
        if not (lo < hi < 0):
            raise ValueError(f"lam_range: need lower < upper < 0, got {lam_range}")
        self.plant = plant
        self.spec = plant.design_spec() if spec is None else spec
        self.problem = problem if problem is not None else DesignProblem(plant, self.spec)
        self.cache = {round(float(d.lam), 6): d for d in designs if isinstance(d, Design)}
        self.boxes = parameter_boxes(plant)
        self.cases, self.spread, self.seed = int(cases), float(spread), int(seed)
        self.t1, self.n_save, self.law = float(t1), int(n_save), law
        self.lam_range = (lo, hi)
        q = np.shape(plant.outputs(plant.initial_state(), np.zeros(plant.ts_model().m)))[-1]
        self.signals = list(signals) if signals is not None else [("z", 0), ("z", min(1, q - 1)), ("u", 0)]
        self.solves = 0

    # ----------------------------------------------------------------------------------
    def design(self, lam: float):
        """The design at lam: from the cache, or one re-solve of the compiled problem."""
        from ..synthesis import Design, DesignError, design_sweep

        key = round(float(lam), 6)
        if key not in self.cache:
            (d,) = design_sweep(self.plant, [float(lam)], self.spec, problem=self.problem, progress=False)
            if not isinstance(d, Design):
                raise DesignError(d.error, status=d.status)
            self.cache[key] = d
            self.solves += 1
        return self.cache[key]

    def values(self, **params) -> dict[str, float]:
        """The chosen parameter values (defaults: the plant's nominal), checked in their boxes."""
        unknown = set(params) - set(self.boxes)
        if unknown:
            raise ValueError(f"params: {sorted(unknown)} have no box on {type(self.plant).__name__} "
                             f"(boxes: {sorted(self.boxes)})")
        out = {}
        for k, (lo, hi) in self.boxes.items():
            v = float(params.get(k, np.asarray(getattr(self.plant, k))))
            if not lo <= v <= hi:
                raise ValueError(f"{k}: {v} is outside its box [{lo}, {hi}]")
            out[k] = v
        return out

    def batch_plant(self, **params):
        """(plant batch, x0 or None): `cases` load cases around the chosen values."""
        import equinox as eqx
        import jax.numpy as jnp

        from ..plants import as_batch

        rng = np.random.default_rng(self.seed)
        vals = self.values(**params)
        if not self.boxes:
            x0 = np.asarray(self.plant.initial_state(), dtype=float)
            scale = np.maximum(np.abs(x0), 1e-2) * max(self.spread, 1e-3) * 10
            return self.plant, jnp.asarray(x0 + rng.uniform(-1, 1, (self.cases, x0.size)) * scale)
        draws = []
        for k, (lo, hi) in self.boxes.items():
            w = self.spread * (hi - lo)
            a, b = max(lo, vals[k] - w), min(hi, vals[k] + w)
            d = rng.uniform(a, b, self.cases)
            d[0] = vals[k]  # case 0 is the chosen point itself
            draws.append(jnp.asarray(d))
        names = list(self.boxes)
        p = eqx.tree_at(lambda q: [getattr(q, k) for k in names], self.plant, draws)
        return as_batch(p, self.cases), None

    def law_of(self, d):
        """The law simulated for design d: `law(d)`, or `control.make_law(law, d)` for a kind
        name (default "smc": eq. (24), the defaults of `SlidingMode`)."""
        from ..control import make_law

        return self.law(d) if callable(self.law) else make_law(self.law, d)

    def simulate(self, lam: float, **params):
        """(design, batched SimResult, plant batch) at lam and the chosen parameters."""
        from ..sim import make_config, simulate

        d = self.design(lam)
        p, x0 = self.batch_plant(**params)
        res = simulate(p, self.law_of(d), make_config(self.t1, n_save=self.n_save), x0=x0)
        return d, res, p

    def _title(self, d, res, params) -> str:
        g = ", ".join(f"gamma_{c} = {v:.4g}" for c, v in d.gamma.items())
        ok = int(np.sum(np.asarray(res.ok)))
        pv = ", ".join(f"{k} = {v:g}" for k, v in self.values(**params).items())
        return (f"lambda = {d.lam:g} ({'verified' if d.verified else 'NOT verified'}; {g})\n"
                f"{pv}{'; ' if pv else ''}{ok}/{np.size(res.ok)} cases ok")

    def update(self, lam: float, **params):
        """Solve (or reuse) the design at lam, simulate the batch, draw it (a Figure)."""
        d, res, _ = self.simulate(lam, **params)
        return _batch(res, self.plant, signals=self.signals, title=self._title(d, res, params))

    def compare(self, lams: Sequence[float], **params):
        """The static fallback: the batch median of every signal for several lambdas on
        shared axes (one colour per lambda, band = 5-95 percentiles). A Figure."""
        from ._style import signal_info

        runs = {float(v): self.simulate(v, **params)[1] for v in lams}
        panels, lims = [], []
        for kind, i in self.signals:
            curves = {}
            for lam, res in runs.items():
                ok = np.asarray(res.ok)
                y = np.asarray(getattr(res, kind))[..., i][ok]
                curves[f"lambda = {lam:g} (median of {ok.sum()})"] = (np.asarray(res.t)[0], np.median(y, axis=0))
            size = np.shape(getattr(next(iter(runs.values())), kind))[-1]
            label, lim = signal_info(self.plant, kind, size)[i] if kind != "sigma" else (f"sigma_{i + 1}", None)
            panels.append((label, curves))
            lims.append(lim)
        pv = ", ".join(f"{k} = {v:g}" for k, v in self.values(**params).items())
        fig = time_panels(panels, limits=lims, title=f"batch medians for {len(runs)} values of lambda" + (f" ({pv})" if pv else ""))
        for ax, (kind, i) in zip(fig.axes, self.signals, strict=True):
            for k, res in enumerate(runs.values()):
                ok = np.asarray(res.ok)
                y = np.asarray(getattr(res, kind))[..., i][ok]
                ax.fill_between(np.asarray(res.t)[0], np.percentile(y, 5, axis=0), np.percentile(y, 95, axis=0),
                                color=f"C{k}", alpha=0.15, lw=0)
        return fig

    # ----------------------------------------------------------------------------------
    def widget(self, lam: float = -30.0):
        """ipywidgets sliders (lambda; one per load parameter) driving `update`, or None
        when ipywidgets is not installed (then call `update` / `compare` directly).
        Sliders update on release; each new lambda is one solve (seconds), cached."""
        try:
            import ipywidgets as W
            from IPython.display import display
        except ImportError:
            return None
        lo, hi = self.lam_range
        sliders = {"lam": W.FloatSlider(value=float(np.clip(lam, lo, hi)), min=lo, max=hi, step=1.0,
                                        description="lambda", continuous_update=False)}
        for k, (a, b) in self.boxes.items():
            sliders[k] = W.FloatSlider(value=float(np.asarray(getattr(self.plant, k))), min=a, max=b,
                                       step=(b - a) / 50, description=k, continuous_update=False)
        out = W.Output()
        status = W.Label(value="")

        def redraw(**kw):
            lam_v = kw.pop("lam")
            status.value = "solving / simulating ..."
            with out:
                out.clear_output(wait=True)
                try:
                    fig = self.update(lam_v, **kw)
                    display(fig)
                    plt.close(fig)
                    status.value = f"{len(self.cache)} design(s) cached, {self.solves} solve(s) so far"
                except Exception as e:  # noqa: BLE001 - shown in the widget, the UI stays usable
                    status.value = f"{type(e).__name__}: {e}"

        W.interactive_output(redraw, sliders)
        return W.VBox([W.HBox(list(sliders.values())[:3]), W.HBox(list(sliders.values())[3:]), status, out])
