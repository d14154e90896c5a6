"""``gp/wind-sweep``: the Euclidean error over the wind's f_m x T grid (thesis Fig. 5.4f), on Ray."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from aerolearn.config import require
from aerolearn.experiments import metrics
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.flight import FlightConfig, check_labels
from aerolearn.experiments.gp.figures import sweep_figure
from aerolearn.experiments.gp.wall import (
    DEFAULT_LABELS,
    GpLearningOptions,
    WallPath,
    WindConfig,
    _fly_set,
)
from aerolearn.parallel import derive_seed, pmap


@dataclass(frozen=True)
class WindSweepConfig:
    """``gp/wind-sweep`` (Fig. 5.4f): f_m x T grid, σ_ω = 0.3.

    Attributes
    ----------
    flight, controllers, learning, path : as in ``gp/wind-wall``
    f_m : mean forces, N
    periods : time periods T, s
    sigma_w : wind noise, N
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(vehicle="quad-m100"))
    controllers: tuple[str, ...] = DEFAULT_LABELS
    learning: GpLearningOptions = field(default_factory=GpLearningOptions)
    path: WallPath = field(default_factory=WallPath)
    f_m: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0)
    periods: tuple[float, ...] = (2.0, 5.0, 10.0, 15.0, 20.0)
    sigma_w: float = 0.3

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(len(self.f_m) > 0 and min(self.f_m) >= 0, "f_m", "non-empty, >= 0 (N)")
        require(len(self.periods) > 0 and min(self.periods) > 0, "periods", "non-empty, > 0 (s)")


def _sweep_cell(job: tuple) -> dict[str, float]:
    """One (f_m, T) cell: every label's Euclidean mean error (m). Module level for Ray."""
    flight, labels, learning, path, wind, seed = job
    ref = path.reference()
    m = flight.load_vehicle().mass
    specs = [(lab, lab, learning.settings(m)) for lab in labels]
    _, runs = _fly_set(
        "gp/wind-sweep", specs, flight, ref, wind, seed, False, t_from=learning.gp_from_s
    )
    return {k: float(v["euclidean_error_mean_m"]) for k, v in runs.items()}


@register
class WindSweepExperiment(Experiment):
    """``gp/wind-sweep``."""

    name = "gp/wind-sweep"
    description = "Euclidean error over the wind's f_m x T grid (thesis Fig. 5.4f), on Ray."
    config_cls = WindSweepConfig

    def quick_config(self, cfg: WindSweepConfig) -> WindSweepConfig:
        return replace(
            cfg,
            f_m=(1.0, 3.0),
            periods=(2.0, 10.0),
            path=replace(cfg.path, width=2.0, z_max=cfg.path.z_min),
            # the fit on 3 s of data takes a fraction of the 15 s fit's 9.3 s
            learning=replace(cfg.learning, gp_long_s=3.0, gp_fit_latency_s=1.0),
        )

    def run(self, cfg: WindSweepConfig, ctx: RunContext) -> ExperimentResult:
        jobs, keys = [], []
        for i, fm in enumerate(cfg.f_m):
            for j, T in enumerate(cfg.periods):
                wind = WindConfig(f_m=fm, period=T, sigma_w=cfg.sigma_w)
                seed = derive_seed(ctx.seed, "cell", i, j)
                jobs.append((cfg.flight, cfg.controllers, cfg.learning, cfg.path, wind, seed))
                keys.append((i, j))
        res = pmap(
            _sweep_cell,
            jobs,
            workers=ctx.workers,
            address=ctx.address,
            desc="wind cells",
            progress=ctx.progress,
            checkpoint_dir=ctx.checkpoint_dir,
        )
        shape = (len(cfg.f_m), len(cfg.periods))
        grid = {lab: np.full(shape, np.nan) for lab in cfg.controllers}
        for (i, j), r in zip(keys, res, strict=True):
            for lab, v in r.items():
                grid[lab][i, j] = v
        runs = {
            lab: {
                "euclidean_error_mean_m": float(np.nanmean(g)),
                "grid_euclidean_error_cm": (100 * g).round(2).tolist(),
            }
            for lab, g in grid.items()
        }
        figures = {}
        rows = []
        if "gp-nmpc" in grid:
            for base in ("nmpc", "nmpc-nmhe"):
                if base in grid:
                    figures[f"improvement_vs_{base}"] = sweep_figure(
                        grid, cfg.f_m, cfg.periods, base
                    )
                    imp = metrics.improvement_pct(grid[base], grid["gp-nmpc"])
                    wi, wj = np.unravel_index(np.nanargmin(imp), imp.shape)
                    rows.append(
                        ThesisRow(
                            f"GP-NMPC vs {base}: cells won / all, worst cell",
                            "weakest at f_m = 1 N, T = 2 s",
                            f"{int(np.sum(imp > 0))}/{imp.size}, worst {imp[wi, wj]:.1f} % at "
                            f"f_m = {cfg.f_m[wi]:g} N, T = {cfg.periods[wj]:g} s",
                        )
                    )
        return ExperimentResult(
            runs=runs,
            figures=figures,
            extra={
                "f_m": list(cfg.f_m),
                "periods": list(cfg.periods),
                "grid_euclidean_error_cm": {
                    k: (100 * g).round(2).tolist() for k, g in grid.items()
                },
            },
            thesis=rows,
            notes=["Rows of each grid: f_m; columns: T. One seed per cell."],
        )
