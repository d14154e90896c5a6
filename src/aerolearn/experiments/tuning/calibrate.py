"""``tuning/calibrate``: K random sets flown through the three modes at N_w = 0; p0(kappa) of
Table 6.1 times kappa, and the kappa that puts p0 in 0.1-0.5 % (issue #22)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import write_bytes
from aerolearn.config import as_enum, require
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.tuning.sessions import _world_note
from aerolearn.experiments.tuning.train_model import resolve_model
from aerolearn.parallel import derive_seed, pmap
from aerolearn.tuning import calibration as cal
from aerolearn.tuning.episodes import FlightModesConfig, tuning_world
from aerolearn.tuning.exploration import ExplorationConfig, SearchSpace, propose
from aerolearn.tuning.grading import GradingConfig
from aerolearn.tuning.stats import binomial_interval
from aerolearn.tuning.tuner import DrawSpec, Plant, draws_task, vehicle_of


@dataclass(frozen=True)
class CalibrateConfig:
    """The difficulty of the benchmark, fixed on random draws alone (issue #22).

    Attributes
    ----------
    draws : random draws K (``eps = 1``, the benchmark's random search; their seeds are derived
        from ``("calibrate", k)``, disjoint from every benchmark session's)
    target_p0 : the pass rate the rule aims at (:func:`~aerolearn.tuning.calibration.choose_kappa`:
        ``ceil(target_p0 K)`` draws pass; default 0.3 %, the middle of the band)
    p0_band : the band ``p0(kappa)`` must lie in (the thesis: one set per 500 random trials,
        0.1-0.5 %)
    min_cap_sets : the least decay cap (6.8), ``-decay ln(r_min / kappa)``, the chosen kappa must
        leave, sets
    heuristic : draw as the benchmark's random search does, with the x/y heuristic
    chunk : draws per task (``--workers`` fly the chunks in parallel)
    model, vehicle, modes, plant, space : the benchmark's (the same model file and world)
    grading : its grading (``kappa`` must be 1: it is what this experiment fixes)
    """

    draws: int = 2000
    target_p0: float = 0.003
    p0_band: tuple[float, float] = (0.001, 0.005)
    min_cap_sets: float = 15.0
    heuristic: bool = True
    chunk: int = 50
    model: str = ""
    vehicle: str = "quad-micro"
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    plant: Plant = Plant.DNN
    space: SearchSpace = field(default_factory=SearchSpace)

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", as_enum(Plant, self.plant, "plant"))
        require(self.draws >= 1, "draws", "must be >= 1")
        require(0 < self.target_p0 < 1, "target_p0", "must be in (0, 1)")
        lo, hi = self.p0_band
        require(0 <= lo < hi <= 1, "p0_band", "must be 0 <= low < high <= 1")
        require(self.min_cap_sets >= 0, "min_cap_sets", "must be >= 0 (sets)")
        require(self.chunk >= 1, "chunk", "must be >= 1")
        require(self.grading.kappa == 1.0, "grading.kappa", "must be 1 (calibrate fixes it)")


def calibration_draws(cfg: CalibrateConfig, seed: int) -> np.ndarray:
    """The ``cfg.draws`` random integer sets (K, 10) of the calibration: random search's draws
    (:func:`~aerolearn.tuning.exploration.propose` with ``eps = 1``) of a session seeded with
    ``derive_seed(seed, "calibrate")``."""
    ex = ExplorationConfig(
        episodes=cfg.draws,
        epsilon=1.0,
        heuristic=cfg.heuristic,
        seed=derive_seed(seed, "calibrate"),
        space=cfg.space,
    )
    return np.array([propose(ex, k, None)[0] for k in range(cfg.draws)], dtype=int)


def read_kappa(path: str | Path) -> tuple[float, dict[str, Any]]:
    """``kappa`` from a ``tuning/calibrate`` run (its output directory or ``metrics.json``), and
    that run's ``extra``.

    Raises
    ------
    ValueError : not a calibration, or its kappa is not finite (no draw passed)
    """
    p = Path(path)
    p = p / "metrics.json" if p.is_dir() else p
    doc = json.loads(p.read_text())
    if doc.get("experiment") != Calibrate.name:
        raise ValueError(
            f"calibration: {p} is a {doc.get('experiment')!r} run, not {Calibrate.name}"
        )
    k = doc.get("extra", {}).get("kappa")
    if not isinstance(k, int | float) or not math.isfinite(k) or k <= 0:
        raise ValueError(f"calibration: {p} has no finite kappa (no random draw passed)")
    return float(k), doc["extra"]


def _chunks(n: int, size: int) -> list[range]:
    return [range(a, min(n, a + size)) for a in range(0, n, size)]


@register
class Calibrate(Experiment):
    """``tuning/calibrate``: the pass rate of random draws against a uniform tolerance factor."""

    name = "tuning/calibrate"
    description = (
        "Ch. 6 (issue #22): K random sets flown through the three modes at N_w = 0; p0(kappa) of "
        "Table 6.1 times kappa, and the kappa that puts p0 in 0.1-0.5 %."
    )
    config_cls = CalibrateConfig

    def quick_config(self, cfg: CalibrateConfig) -> CalibrateConfig:
        # 12 draws cannot resolve 0.3 %: the quick run aims at a quarter of them passing
        return replace(cfg, draws=12, chunk=6, target_p0=0.25)

    def run(self, cfg: CalibrateConfig, ctx: RunContext) -> ExperimentResult:
        model = (
            resolve_model(cfg.model, ctx, cfg.vehicle, cfg.modes.profile)
            if cfg.plant is Plant.DNN
            else Path("-")
        )
        ints = calibration_draws(cfg, ctx.seed)
        weights = np.array([cfg.space.weights(n) for n in ints])
        chunks = _chunks(cfg.draws, cfg.chunk)
        specs = [
            DrawSpec(
                tuple(tuple(float(v) for v in weights[i]) for i in c),
                str(model),
                cfg.vehicle,
                cfg.modes,
                cfg.grading,
                cfg.plant,
            )
            for c in chunks
        ]
        t0 = time.perf_counter()
        done = _cached_chunks(specs, ctx)
        wall = time.perf_counter() - t0
        values = np.concatenate([d[0] for d in done]) if done else np.zeros((0, 3, 13))
        status = [st for d in done for st in d[1]]
        draw_wall = np.array([w for d in done for w in d[2]])
        import io

        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            ints=ints,
            weights=weights,
            values=values,
            status=np.array(status, dtype=str).reshape(len(status), 3),
            wall_s=draw_wall,
            labels=np.array(cal.LABELS),
        )
        write_bytes(ctx.out_dir / "draws.npz", buf.getvalue())

        ratios = cal.worst_ratios(values)
        k_star = cal.choose_kappa(ratios, cfg.target_p0)
        n = len(ratios)
        finite = math.isfinite(k_star)
        p0 = float(cal.pass_rate(ratios, k_star)) if finite else 0.0
        lo, hi = binomial_interval(round(p0 * n), n)
        cap = cal.cap_sets(ratios, k_star, cfg.grading.decay) if finite else -math.inf
        p1 = float(cal.pass_rate(ratios, 1.0))
        lo1, hi1 = binomial_interval(round(p1 * n), n)
        rej = cal.rejections(values, k_star if finite else 1.0)
        sole = cal.sole_rejections(values, k_star if finite else 1.0)
        worst = int(np.argmax(rej))
        in_band = cfg.p0_band[0] <= p0 <= cfg.p0_band[1]
        cap_ok = cap >= cfg.min_cap_sets
        extra: dict[str, Any] = {
            "kappa": k_star,
            "p0": p0,
            "p0_ci_low": lo,
            "p0_ci_high": hi,
            "cap_sets": cap,
            "draws": float(n),
            "target_p0": cfg.target_p0,
            "p0_in_band": float(in_band),
            "cap_ok": float(cap_ok),
            "p0_table_6_1": p1,
            "p0_table_6_1_ci_low": lo1,
            "p0_table_6_1_ci_high": hi1,
            "cap_sets_table_6_1": cal.cap_sets(ratios, 1.0, cfg.grading.decay),
            "r_min": float(np.min(ratios)) if n else math.nan,
            "unfinished_draws": float(sum(any(x != "ok" for x in st) for st in status)),
            "p0_curve": {
                f"{k:g}": float(cal.pass_rate(ratios, k))
                for k in (0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0)
            },
            "most_rejecting_table_6_1": cal.LABELS[int(np.argmax(cal.rejections(values, 1.0)))],
            "most_rejecting": cal.LABELS[worst],
            "most_rejecting_fraction": float(rej.flat[worst]),
            "rejections": {lab: float(v) for lab, v in zip(cal.LABELS, rej.flat, strict=True)},
            "sole_rejections": {
                lab: float(v) for lab, v in zip(cal.LABELS, sole.flat, strict=True)
            },
            "wall_s": wall,
            "workers": ctx.workers,
            "draw_wall_s_mean": float(np.mean(draw_wall)) if draw_wall.size else math.nan,
            "model": str(model),
            "plant": tuning_world(vehicle_of(cfg.vehicle), cfg.modes).meta(),
        }
        notes = [
            f"{n} random draws (eps = 1, {'with' if cfg.heuristic else 'without'} the x/y "
            f"heuristic) flown through the three modes to their ends at N_w = 0, "
            f"{wall:.0f} s of wall time on {ctx.workers} worker(s), "
            f"{extra['draw_wall_s_mean']:.2f} s per draw; all 39 criteria per draw in draws.npz.",
            f"Rule (fixed before any benchmark): kappa = the {max(1, math.ceil(cfg.target_p0 * n - 1e-9))}"
            f"-th smallest worst ratio (criterion / Table 6.1 tolerance, the worst of 39), "
            "halfway to the next one.",
            f"kappa = {k_star:.4g}: p0 = {100 * p0:.3g} % (95 % exact interval "
            f"{100 * lo:.3g}-{100 * hi:.3g} %), "
            + ("inside" if in_band else "OUTSIDE")
            + f" the band {100 * cfg.p0_band[0]:g}-{100 * cfg.p0_band[1]:g} %; decay cap "
            f"-{cfg.grading.decay:g} ln(r_min / kappa) = {cap:.1f} sets, "
            + ("at or above" if cap_ok else "BELOW")
            + f" {cfg.min_cap_sets:g}.",
            f"At kappa = 1 (Table 6.1 as printed) p0 = {100 * p1:.3g} % "
            f"({100 * lo1:.3g}-{100 * hi1:.3g} %).",
            f"The criterion that rejects most draws at kappa: {cal.LABELS[worst]} "
            f"({100 * rej.flat[worst]:.1f} % of the draws).",
            _world_note(cfg.modes, cfg.plant),
        ]
        if not (in_band and cap_ok):
            notes.append(
                "No kappa of this rule satisfies both the band and the cap on these draws: the "
                "issue then asks for another knob (measurement noise or latency)."
            )
        return ExperimentResult(
            runs={"calibration": {k: v for k, v in extra.items() if isinstance(v, float)}},
            extra=extra,
            figures={"p0_kappa": _p0_figure(ratios, k_star, cfg)},
            thesis=[
                ThesisRow(
                    "random draws passing at N_w = 0",
                    "about 0.2 % (1.0 set per 500 trials)",
                    f"{100 * p1:.2f} % at kappa 1; {100 * p0:.2f} % at kappa {k_star:.3g}",
                )
            ],
            notes=notes,
        )


def _cached_chunks(specs: list[Any], ctx: RunContext) -> list[Any]:
    """Fly the chunks (in parallel on ``ctx.workers``), each kept under the checkpoint directory
    as it finishes when there is one, so a resumed run flies only the missing ones."""
    root = ctx.checkpoint_dir / "calibrate" if ctx.checkpoint_dir else None
    return pmap(draws_task, specs, ctx.workers, ctx.address, "draws", ctx.progress, root)


def _p0_figure(ratios: np.ndarray, kappa: float, cfg: CalibrateConfig) -> Any:
    """p0(kappa) of the draws (log scale), the band, the chosen kappa, and the decay cap."""
    import matplotlib.pyplot as plt

    fin = ratios[np.isfinite(ratios)]
    top = max(1.5, float(np.quantile(fin, 0.5)) if fin.size else 1.5)
    low = 0.8 * float(np.min(fin)) if fin.size else 0.05
    grid = np.geomspace(min(low, 0.5 * top), top, 400)
    p = np.asarray(cal.pass_rate(ratios, grid))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.step(grid, 100 * np.maximum(p, 1e-9), where="post", label=f"p0 of {len(ratios)} draws")
    ax.axhspan(100 * cfg.p0_band[0], 100 * cfg.p0_band[1], color="C2", alpha=0.2, label="band")
    if math.isfinite(kappa):
        ax.axvline(kappa, color="C3", ls="--", label=f"kappa = {kappa:.3g}")
    ax.axvline(1.0, color="0.5", lw=0.8, ls=":", label="Table 6.1 (kappa = 1)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(100 * 0.5 / max(1, len(ratios)), 100)
    ax.set_xlabel("tolerance factor kappa on Table 6.1")
    ax.set_ylabel("random draws passing, p0 [%]")
    if fin.size:
        ax2 = ax.twinx()
        cap = -cfg.grading.decay * np.log(float(np.min(fin)) / grid)
        ax2.plot(grid, cap, color="C1", lw=0.8, label="decay cap")
        ax2.axhline(cfg.min_cap_sets, color="C1", lw=0.6, ls=":")
        ax2.set_ylabel("decay cap -50 ln(r_min / kappa) [sets]", color="C1")
        ax2.set_ylim(0, max(2 * cfg.min_cap_sets, 10.0))
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("pass rate of random search against the tolerance factor")
    fig.tight_layout()
    return fig
