"""A DNN checkpoint records the world its data came from, and the tuning experiments use a default
checkpoint only for the world it was trained in."""

import warnings

import numpy as np
import pytest

pytest.importorskip("torch")

from aerolearn.experiments.base import RunContext
from aerolearn.experiments.tuning import train_model as tm
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning.data import FlightDataset
from aerolearn.tuning.model import (
    DnnModel,
    ModelProvenanceWarning,
    TrainConfig,
    provenance_mismatch,
    train_model,
)
from aerolearn.tuning.training import TrainModelConfig, training_provenance

FLIGHT = {"source": "flights", "vehicle": "quad-micro", "profile": "flight", "seed": "3"}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    rng = np.random.default_rng(0)
    ds = FlightDataset(
        [rng.normal(size=(120, 12)) * 0.1 for _ in range(3)],
        [rng.normal(size=(120, 4)) * 0.1 for _ in range(3)],
    )
    model = train_model(ds, TrainConfig(max_epochs=1, batch_size=64), progress=False)
    return model, tmp_path_factory.mktemp("prov")


def test_the_checkpoint_keeps_its_provenance(tiny):
    model, tmp = tiny
    model.provenance = dict(FLIGHT)
    model.save(tmp / "a.pt")
    assert DnnModel.load(tmp / "a.pt").provenance == FLIGHT


def test_training_records_the_world_of_its_flights():
    cfg = TrainModelConfig(vehicle="quad-micro", profile=PlantProfile.IDEAL, n_flights=7)
    prov = training_provenance(cfg, seed=11)
    assert prov["source"] == "flights" and prov["profile"] == "ideal" and prov["seed"] == "11"
    assert prov["vehicle"] == "quad-micro" and prov["flights"] == "7"
    assert training_provenance(TrainModelConfig(csv="d.csv"), 0)["source"] == "csv"


def test_mismatches_are_named():
    assert provenance_mismatch(FLIGHT, "quad-micro", "flight") is None
    why = provenance_mismatch(FLIGHT, "quad-micro", "ideal")
    assert why is not None and "'flight' world" in why and "'ideal'" in why
    assert "not recorded" in (provenance_mismatch({}, "quad-micro", "flight") or "")
    assert provenance_mismatch({"source": "csv"}, "quad-micro", "ideal") is None


def test_a_default_model_of_another_world_is_not_used(tiny, tmp_path, monkeypatch):
    model, _ = tiny
    model.provenance = dict(FLIGHT)
    default = tmp_path / "default.pt"
    model.save(default)
    monkeypatch.setattr(tm, "DEFAULT_MODEL", default)
    trained = []
    monkeypatch.setattr(tm, "train_dnn", lambda cfg, out, seed, progress: trained.append(cfg))
    ctx = RunContext(seed=0, progress=False, out_dir=tmp_path / "run")
    # the same world: the default checkpoint serves
    assert tm.resolve_model("", ctx, "quad-micro", PlantProfile.FLIGHT) == default
    assert trained == []
    # another world: a warning that names both, and a model trained for this one
    with pytest.warns(ModelProvenanceWarning, match="'flight' world"):
        got = tm.resolve_model("", ctx, "quad-micro", PlantProfile.IDEAL)
    assert got == tmp_path / "run" / "dnn" / "model.pt"
    assert len(trained) == 1 and trained[0].profile is PlantProfile.IDEAL
    # a path the user gives is used, with the warning
    with pytest.warns(ModelProvenanceWarning):
        assert tm.resolve_model(str(default), ctx, "quad-micro", PlantProfile.IDEAL) == default
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert tm.resolve_model(str(default), ctx, "quad-micro", PlantProfile.FLIGHT) == default
