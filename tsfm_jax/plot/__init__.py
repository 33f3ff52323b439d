"""Figures from the library's result types (matplotlib; every function returns a Figure).

- `trajectory(res or {label: res}, plant, x=, z=, u=, sigma=)`: chosen states / outputs
  with the plant's constraint limits, the inputs u and the sliding variables sigma;
- `batch(res, plant, signals=)`: a batch of cases as median, percentile band and worst case;
- `heatmap(x, y, {name: values})` and `sweep_heatmap(sweep_summary, cases, metric=, x=, y=)`:
  a metric over two parameters (a grid, or scattered load cases binned);
  `sweep_heatmap("sweep.json", metric=, x=, y=)` draws the files of `tsfm-jax sweep`
  (`read_sweep` reads them);
- `lambda_tradeoff(designs, metrics)`: certified gamma (and simulated metrics) against lambda;
- `learning_curve(refine_result)`: training objective per step, held-out cost before / after;
- `certificate(design)`: gamma beside the true worst squared H2 norms it bounds, per channel;
- `eigenvalues(design, model)`, `eigenvalues_vs_lambda(designs, model)`: Lemma 3 at a glance;
- `time_panels(panels)`: the generic stacked time-series figure the others build on;
- `save(fig, path)`: PNG written atomically. `Explorer` (plot.explore): interactive lambda
  and load-mass sliders in a notebook.

What each quantity means: docs/METHOD.md (sections 2, 3, 5).
"""

from ._style import STYLES as STYLES, save as save
from .certificate import (
    certificate as certificate,
    eigenvalues as eigenvalues,
    eigenvalues_vs_lambda as eigenvalues_vs_lambda,
)
from .explore import Explorer as Explorer
from .learning import learning_curve as learning_curve
from .sweep_files import read_sweep as read_sweep
from .sweeps import heatmap as heatmap, lambda_tradeoff as lambda_tradeoff, sweep_heatmap as sweep_heatmap
from .time import batch as batch, time_panels as time_panels, trajectory as trajectory
