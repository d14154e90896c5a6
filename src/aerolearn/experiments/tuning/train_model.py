"""``tuning/train-model``: physics-plant flight data at 50 Hz and the five-lane DNN robot model
(thesis Fig. 6.1); the model the other tuning experiments read."""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.parallel import derive_seed
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning.data import training_world
from aerolearn.tuning.model import DnnModel, ModelProvenanceWarning, provenance_mismatch
from aerolearn.tuning.training import TrainModelConfig, quick_train_config, train_dnn
from aerolearn.tuning.tuner import vehicle_of

#: where ``tuning/train-model`` writes its checkpoint by default
DEFAULT_MODEL = Path("runs") / "tuning-train-model" / "model.pt"


@register
class TrainModel(Experiment):
    """``tuning/train-model``: the DNN robot model of thesis §6.4.1."""

    name = "tuning/train-model"
    description = (
        "Ch. 6: physics-plant flight data at 50 Hz and the five-lane DNN robot model (Fig. 6.1)."
    )
    config_cls = TrainModelConfig

    def quick_config(self, cfg: TrainModelConfig) -> TrainModelConfig:
        return quick_train_config(cfg)

    def run(self, cfg: TrainModelConfig, ctx: RunContext) -> ExperimentResult:
        import matplotlib.pyplot as plt

        t0 = time.perf_counter()
        model = train_dnn(cfg, ctx.out_dir, derive_seed(ctx.seed, "data"), ctx.progress)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.semilogy(model.history["train_loss"], label="train")
        ax.semilogy(model.history["val_loss"], label="validation")
        ax.set_xlabel("epoch")
        ax.set_ylabel("standardized MSE")
        ax.legend()
        m = dict(model.metrics)
        m["wall_s"] = time.perf_counter() - t0
        extra = {**m, "dataset_hash": model.dataset_hash, "model": str(ctx.out_dir / "model.pt")}
        if not (cfg.csv or cfg.logs):
            extra["plant"] = _training_plant(cfg)
        return ExperimentResult(
            runs={"dnn": m},
            figures={"learning_curves": fig},
            extra=extra,
            thesis=[
                ThesisRow("training samples", "510,000 (real robot)", f"{m['train_samples']:.0f}"),
                ThesisRow("epochs", "6500", f"{m['epochs']:.0f} (early stopping)"),
                ThesisRow(
                    "open-loop position error after 2 s",
                    "not reported",
                    f"{100 * m['open_loop_pos_err_2s']:.1f} cm (p90 "
                    f"{100 * m['open_loop_pos_err_2s_p90']:.1f} cm)",
                ),
            ],
            notes=[
                _data_note(cfg, ctx.out_dir),
                "Targets are state increments; positions enter relative to the current one.",
            ],
        )


def _training_plant(cfg: TrainModelConfig) -> dict[str, Any]:
    """The world of the training flights (``extra["plant"]``)."""

    return training_world(vehicle_of(cfg.vehicle), cfg.profile).meta()


def _data_note(cfg: TrainModelConfig, out_dir: Path) -> str:
    if cfg.logs:
        extra = out_dir / "dataset-notes.txt"
        how = extra.read_text().strip().replace("\n", "; ") if extra.is_file() else ""
        return f"Data: the flight logs {', '.join(cfg.logs)} at 50 Hz ({how})."
    if cfg.csv:
        return f"Data: the user table {cfg.csv} (50 Hz)."
    seen = (
        "the sensing setup's estimate the NMPC saw (not the true state)"
        if cfg.profile is PlantProfile.FLIGHT
        else "the exact state"
    )
    return (
        "Data: the ch. 6 NMPC (pre-tuned set or random sets of (6.4)) on the physics "
        f"plant of the '{cfg.profile.value}' profile over random setpoints with Gaussian command "
        f"excitation, 50 Hz; the dataset holds {seen}."
    )


def resolve_model(
    path: str,
    ctx: RunContext,
    vehicle: str = "quad-micro",
    profile: PlantProfile = PlantProfile.FLIGHT,
) -> Path:
    """The DNN checkpoint to use: ``path``, else the default train-model output if it was trained
    for ``vehicle`` in the world of ``profile``, else train one (its training flights in that
    world). A given ``path`` whose recorded world differs is used, with a
    :class:`~aerolearn.tuning.model.ModelProvenanceWarning` that names both worlds."""
    if path:
        why = provenance_mismatch(DnnModel.load(path).provenance, vehicle, profile.value)
        if why:
            warnings.warn(f"model {path}: {why}", ModelProvenanceWarning, stacklevel=2)
        return Path(path)
    if DEFAULT_MODEL.exists():
        why = provenance_mismatch(DnnModel.load(DEFAULT_MODEL).provenance, vehicle, profile.value)
        if why is None:
            return DEFAULT_MODEL
        warnings.warn(
            f"the default model {DEFAULT_MODEL} is not used: {why}; training one",
            ModelProvenanceWarning,
            stacklevel=2,
        )
    cfg = TrainModelConfig(vehicle=vehicle, profile=profile)
    if ctx.quick:
        cfg = TrainModel().quick_config(cfg)
    train_dnn(cfg, ctx.out_dir / "dnn", derive_seed(ctx.seed, "data"), ctx.progress)
    return ctx.out_dir / "dnn" / "model.pt"
