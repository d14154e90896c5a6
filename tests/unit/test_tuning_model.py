"""The five-lane DNN of Fig. 6.1, its normalization and checkpoint, the CSV layout, the DNN plant."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from aerolearn.errors import LogFormatError  # noqa: E402
from aerolearn.models.params import load_vehicle  # noqa: E402
from aerolearn.sim.profile import PlantProfile  # noqa: E402
from aerolearn.tuning.data import FlightDataset, collect_flights, load_table  # noqa: E402
from aerolearn.tuning.model import (  # noqa: E402
    DnnModel,
    DnnPlant,
    Normalization,
    NumpyNetwork,
    TrainConfig,
    build_network,
    evaluate_model,
    open_loop,
    split_lanes,
    train_model,
    windows,
)


def _toy_dataset(n_flights=3, n=120, seed=0):
    rng = np.random.default_rng(seed)
    return FlightDataset(
        [rng.normal(size=(n, 12)) for _ in range(n_flights)],
        [rng.normal(size=(n, 4)) for _ in range(n_flights)],
    )


def test_five_lane_shapes_and_numpy_forward_match():
    torch.set_num_threads(1)
    net = build_network(40)
    z = np.random.default_rng(1).normal(size=(7, 40, 16))
    lanes = split_lanes(z)
    assert [a.shape for a in lanes] == [(7, 120)] * 4 + [(7, 160)]
    out = net(*[torch.as_tensor(a, dtype=torch.float32) for a in lanes])
    assert tuple(out.shape) == (7, 12)
    # Fig. 6.1 layer sizes
    assert [m.out_features for m in net.lanes[0] if hasattr(m, "out_features")] == [16, 16]
    assert [m.out_features for m in net.controls if hasattr(m, "out_features")] == [32, 32]
    assert net.state_join[0].in_features == 64 and net.join[0].out_features == 32
    assert net.out.out_features == 12
    npy = NumpyNetwork(net.state_dict())(lanes)
    assert npy == pytest.approx(out.detach().numpy(), abs=1e-5)


def test_normalization_round_trip_and_windows():
    ds = _toy_dataset()
    x, y = windows(ds, 40)
    assert x.shape == (3 * (120 - 40), 40, 16) and y.shape == (x.shape[0], 12)
    assert np.all(x[:, -1, 0:3] == 0)  # positions relative to the current one
    s0 = ds.states[0]
    assert y[0] == pytest.approx(s0[40] - s0[39])
    norm = Normalization.fit(x, y)
    z = norm.encode(x)
    assert np.abs(z.reshape(-1, 16)[:, 3:].mean(0)).max() < 1e-8
    assert norm.decode_inputs(z) == pytest.approx(x)
    assert norm.decode_target(norm.encode_target(y)) == pytest.approx(y)


def test_csv_layout_round_trip(tmp_path):
    ds = _toy_dataset(2, 50)
    ds.to_table(tmp_path / "log.csv")
    back = load_table(tmp_path / "log.csv")
    assert len(back.states) == 2
    for a, b in zip(ds.states + ds.commands, back.states + back.commands, strict=True):
        assert np.array_equal(a, b)
    (tmp_path / "bad.csv").write_text("x,y\n1,2\n")
    with pytest.raises(LogFormatError, match="missing column"):
        load_table(tmp_path / "bad.csv")


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    veh = load_vehicle("quad-micro")
    # the ideal plant: these tests check the DNN's mechanics and its fidelity to the physics it
    # saw; on flight its data are the noisy estimates (tests/unit/test_tuning_world.py), and the
    # held-out check below passed there with a 3 % margin only (0.2005 m against 0.206 m)
    ds = collect_flights(veh, n_flights=14, duration=12.0, seed=4, profile=PlantProfile.IDEAL)
    held = collect_flights(veh, n_flights=1, duration=10.0, seed=99, profile=PlantProfile.IDEAL)
    # trained until early stopping (patience 15): a 60-epoch cap stopped it while the validation
    # loss still fell, and the held-out check below then hung on the CPU's rounding (seed 0 gave
    # 0.24 m on an AVX2 EPYC, against 0.16-0.20 m for seeds 1-3; to convergence 0.15-0.18 m)
    model = train_model(
        ds, TrainConfig(max_epochs=150, patience=15, batch_size=128, lr=2e-3), progress=False
    )
    path = tmp_path_factory.mktemp("m") / "model.pt"
    model.save(path)
    return veh, ds, held, model, path


def test_checkpoint_carries_normalization_and_dataset_hash(small_model):
    _, ds, _, model, path = small_model
    back = DnnModel.load(path)
    assert back.dataset_hash == ds.hash() == model.dataset_hash
    assert back.norm == model.norm
    w = np.hstack([ds.states[0][:40], ds.commands[0][:40]])[None]
    assert back.predict(w) == pytest.approx(model.predict(w))
    assert model.history["val_loss"][-1] < model.history["val_loss"][0]


def test_dnn_plant_agrees_with_physics_on_a_held_out_flight(small_model):
    _, _, held, model, _ = small_model
    reported = model.metrics["open_loop_pos_err_2s_p90"]
    s, c = held.states[0], held.commands[0]
    m = evaluate_model(model, held)
    assert m["open_loop_pos_err_2s"] <= reported
    # and it has learnt the dynamics: far better than holding the position for 2 s
    hold = np.mean(
        [np.linalg.norm(s[k + 100, 0:3] - s[k, 0:3]) for k in range(39, len(s) - 101, 25)]
    )
    assert m["open_loop_pos_err_2s"] < 0.5 * hold
    # the DNN plant stepped with the recorded commands is the same open-loop roll-out, to the
    # bit: its single-window fast path does the batch predict's arithmetic
    plant = DnnPlant(model)
    k = 39
    plant.buf[:, 0:12], plant.buf[:, 12:16] = s[: k + 1], c[: k + 1]
    xs = [plant.step(c[k + i]) for i in range(100)]
    ol = open_loop(model, s, c, k, 100)
    np.testing.assert_array_equal(np.asarray(xs), ol[1:])
    # a window written from outside is used as written (no stale cached velocity)
    plant.buf[:, 0:12], plant.buf[:, 12:16] = s[: k + 1], c[: k + 1]
    np.testing.assert_array_equal(plant.step(c[k]), ol[1])


def test_torch_is_not_imported_with_aerolearn():
    import subprocess
    import sys

    code = (
        "import sys, aerolearn, aerolearn.experiments.catalog, aerolearn.tuning.model, "
        "aerolearn.tuning.tuner; assert 'torch' not in sys.modules; assert 'optuna' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
