"""Learning from flight logs: the DNN dataset of ch. 6 and the GP prior of ch. 5 (docs/learn-from-log.md)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from aerolearn.cli import main
from aerolearn.errors import ConfigError, LogFormatError
from aerolearn.io import LogWarning, load_flight_log
from aerolearn.io.learning import ThrustModel, learning_segments
from aerolearn.io.tabular import write_table
from aerolearn.learning.from_log import GpPrior, disturbance_targets, learn_gp_prior
from aerolearn.learning.gp import MixtureConfig
from aerolearn.models.params import GRAVITY, load_vehicle
from aerolearn.tuning.data import FlightDataset, dataset_from_log, from_logs
from aerolearn.tuning.model import DnnModel, TrainConfig, train_model, windows

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("AEROLEARN_SHARED_DATA", REPO.parent / "shared" / "data"))
ULG = DATA / "px4-sitl-takeoff.ulg"
needs_log = pytest.mark.skipif(
    not ULG.is_file(), reason=f"the PX4 sample log is not at {ULG} (../shared/data of the repo)"
)
WIND = (0.3, -0.2, 0.0)  # N, world frame
#: a quick mixture: 6 s of long-term data (100 samples at 50 Hz, stride 3)
QUICK_GP = MixtureConfig(long_s=6.0, fit_samples=100)


def _flight(noise: bool):
    from aerolearn.control.pid import PidConfig, PidController
    from aerolearn.references.trajectories import SequentialSetpoints, random_setpoints
    from aerolearn.sim.disturbances import ConstantForce
    from aerolearn.sim.runner import simulate
    from aerolearn.sim.sensors import SensorConfig
    from aerolearn.sim.settings import RunnerConfig

    v = load_vehicle("quad-micro")
    pts = random_setpoints(10, seed=1, start=(0.0, 0.0, 1.5), min_step=0.3)
    ref = SequentialSetpoints(points=pts, dwell=2.0, transition=0.0)
    std = (0.002,) * 3 + (0.005,) * 3 + (0.002,) * 3 + (0.01,) * 3 if noise else (0.0,) * 12
    log = simulate(
        v,
        PidController(PidConfig(mass=v.mass), name="pid"),
        ref,
        20.0,
        disturbances=[ConstantForce(force=WIND)],
        config=RunnerConfig(sensors=SensorConfig(noise_std=std)),
        seed=0,
    )
    assert log.meta["exit_status"] == "ok"
    return v, log


@pytest.fixture(scope="module")
def sim():
    return _flight(noise=False)


@pytest.fixture(scope="module")
def px4_log():
    if not ULG.is_file():
        pytest.skip(f"the PX4 sample log is not at {ULG}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        return load_flight_log(ULG)


def _max_thrust(v) -> float:
    return v.n_rotors * v.KF * v.omega_max**2


# ------------------------------------------------------------------------------------- DNN data
def test_simulator_log_as_csv_gives_the_same_dataset(sim, tmp_path):
    v, log = sim
    csv = write_table(log, tmp_path / "sim.csv", max_thrust_N=_max_thrust(v))
    direct, _ = dataset_from_log(log, chunk_s=5.0)
    via_csv, notes = from_logs([csv], thrust=ThrustModel(mass_kg=v.mass), chunk_s=5.0)
    assert len(direct.states) == len(via_csv.states) == 4  # 20 s in 5 s flights
    for a, b in zip(direct.states, via_csv.states, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    for a, b in zip(direct.commands, via_csv.commands, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)  # normalized thrust back to N exactly
    # state in aerolearn's ordering: z up near 1.5 m, thrust about the weight
    s, c = via_csv.states[0], via_csv.commands[0]
    assert 1.0 < np.median(s[:, 2]) < 2.0
    assert abs(np.median(c[:, 3]) - v.mass * GRAVITY) < 0.1 * v.mass * GRAVITY
    assert any("F_max" in n for n in notes)


def test_dataset_errors_name_what_is_missing(sim, tmp_path):
    v, log = sim
    table = load_flight_log(write_table(log, tmp_path / "f.csv", max_thrust_N=_max_thrust(v)))
    with pytest.raises(LogFormatError, match="mass"):
        dataset_from_log(table)  # normalized thrust and no mass
    with pytest.raises(LogFormatError, match="max_thrust_N"):
        write_table(log, tmp_path / "g.csv")  # a simulator log's thrust is in N
    rotor = type(log)(**{**log.__dict__, "meta": {**log.meta, "command_kind": "actuators"}})
    with pytest.raises(LogFormatError, match="'actuators'"):
        dataset_from_log(rotor)
    with pytest.raises(LogFormatError, match="no flight"):
        dataset_from_log(log, chunk_s=0.5, min_s=1.0)


def test_gaps_and_dropped_measurements_split_flights(sim):
    _, log = sim
    gap = np.zeros(len(log))
    gap[400:420] = 1.0
    meas = log.meas.copy()
    meas[700] = np.nan
    cut = type(log)(**{**log.__dict__, "meas": meas, "ctrl": {**log.ctrl, "gap": gap}})
    segs = learning_segments(cut, use_meas=True).segments
    assert len(segs) == 3
    assert all(np.all(np.isfinite(s.state)) for s in segs)
    assert sum(len(s.t) for s in segs) < len(log) - 20


@needs_log
def test_px4_dataset_is_the_airborne_flight_in_newtons(px4_log):
    ds, notes = dataset_from_log(px4_log, thrust=ThrustModel(mass_kg=1.5))
    assert len(ds.states) == 1 and 300 < ds.n_samples < 330  # 19.3-25.6 s at 50 Hz
    s, c = ds.states[0], ds.commands[0]
    assert s[:, 2].max() > 1.5  # climbs to about 2 m, z up
    # hover thrust = the weight: median thrust within 10 % of m g over the flight
    assert abs(np.median(c[:, 3]) - 1.5 * GRAVITY) < 0.1 * 1.5 * GRAVITY
    assert any("airborne" in n for n in notes)


def _train_and_check(ds: FlightDataset, cfg: TrainConfig, tmp_path) -> dict:
    """Train; check normalization, the checkpoint's hash; return one-step errors vs ZOH."""
    model = train_model(ds, cfg, progress=False)
    train, _ = ds.split(cfg.val_fraction, cfg.seed)
    x, y = windows(train, cfg.window)
    z = model.norm.encode_target(y)
    zin = model.norm.encode(x).reshape(-1, 16)
    np.testing.assert_allclose(zin.mean(0), 0.0, atol=1e-6)
    np.testing.assert_allclose(z.mean(0), 0.0, atol=1e-6)
    np.testing.assert_allclose(z.std(0)[np.asarray(model.norm.out_std) > 1e-6], 1.0, atol=1e-6)
    model.save(tmp_path / "model.pt")
    back = DnnModel.load(tmp_path / "model.pt")
    assert back.dataset_hash == ds.hash() and len(ds.hash()) == 64
    # one-step errors on the whole log (training flights included)
    xa, ya = windows(ds, cfg.window)
    cur = xa[:, -1, 0:12]  # windows are relative to the last position; so are the predictions
    err = back.predict(xa) - (cur + ya)
    return {
        "model_vel": float(np.sqrt(np.mean(err[:, 3:6] ** 2))),
        "zoh_vel": float(np.sqrt(np.mean(ya[:, 3:6] ** 2))),
        "model_w": float(np.sqrt(np.mean(err[:, 5] ** 2))),
        "zoh_w": float(np.sqrt(np.mean(ya[:, 5] ** 2))),
        "metrics": back.metrics,
    }


def test_train_from_simulator_csv_beats_zero_order_hold(sim, tmp_path):
    v, log = sim
    csv = write_table(log, tmp_path / "sim.csv", max_thrust_N=_max_thrust(v))
    ds, _ = from_logs([csv], thrust=ThrustModel(mass_kg=v.mass), chunk_s=5.0)
    cfg = TrainConfig(window=40, max_epochs=30, patience=30, batch_size=64, val_fraction=0.25)
    r = _train_and_check(ds, cfg, tmp_path)
    assert r["model_vel"] < 0.7 * r["zoh_vel"], r
    m = r["metrics"]
    assert m["one_step_vel_rmse"] < m["zoh_one_step_vel_rmse"]


@needs_log
def test_train_from_px4_log_beats_zero_order_hold(px4_log, tmp_path):
    # 6.3 s airborne: three 2 s flights (two to train, one to validate)
    ds, _ = dataset_from_log(px4_log, thrust=ThrustModel(mass_kg=1.5), chunk_s=2.0)
    assert len(ds.states) == 3
    cfg = TrainConfig(window=40, max_epochs=100, patience=100, batch_size=32, val_fraction=0.34)
    r = _train_and_check(ds, cfg, tmp_path)
    # the take-off and landing: the vertical velocity follows the thrust command
    assert r["model_w"] < 0.8 * r["zoh_w"], r
    assert r["model_vel"] < r["zoh_vel"], r


@needs_log
def test_train_model_experiment_reads_logs(px4_log, tmp_path):
    csv = write_table(px4_log, tmp_path / "flight.csv")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(  # the mass of quad-m100 scales the thrust (the SITL vehicle's is unknown)
        f'vehicle = "quad-m100"\nlogs = ["{ULG}", "{csv}"]\nlog_chunk_s = 2.0\n'
        "[train]\nmax_epochs = 3\nbatch_size = 64\n"
    )
    out = tmp_path / "run"
    code = main(
        ["run", "tuning/train-model", "--config", str(cfg), "--out", str(out), "--no-progress"]
    )
    assert code == 0
    doc = json.loads((out / "metrics.json").read_text())
    ds = FlightDataset.load(out / "dataset.npz")
    assert len(ds.states) == 6  # each log: three 2 s flights
    assert DnnModel.load(out / "model.pt").dataset_hash == ds.hash()
    assert json.dumps(doc).count(ds.hash()) >= 1
    assert "flight logs" in (out / "report.md").read_text()


# ------------------------------------------------------------------------------------- GP prior
def test_gp_prior_recovers_a_constant_wind_force(sim, tmp_path):
    """Noise-free measurements: the residual holds the wind only (the nominal model is the plant's
    translational model; the rest is the attitude loop's thrust realization), so the learned force
    is within 0.01 N (3 % of 0.3 N) on every axis."""
    v, log = sim
    prior = learn_gp_prior(log, v.mass, mixture=QUICK_GP)
    f = [prior.metrics[f"gp_force_mean_{ax}_N"] for ax in "xyz"]
    np.testing.assert_allclose(f, WIND, atol=0.01)
    for h in prior.hypers:
        assert np.all(np.isfinite(h.lengthscales)) and h.signal_var > 0
    # through a file and into the GP-NMPC, ready from the first sample
    from aerolearn.control.gp_nmpc import GpNmpc, GpNmpcConfig, chapter5_nmpc

    path = prior.save(tmp_path / "prior.npz")
    ctrl = GpNmpc(
        GpNmpcConfig(nmpc=chapter5_nmpc(v.mass), mixture=QUICK_GP, prior=str(path), rate_hz=50.0)
    )
    assert ctrl.mixture.ready
    tail = disturbance_targets(log, v.mass).xi[-8:]
    for k, xi in enumerate(tail):
        ctrl.mixture.add(0.02 * k, xi)
    mean, _ = ctrl.mixture.predict()
    np.testing.assert_allclose(mean, WIND, atol=0.02)
    with pytest.raises(ConfigError, match="Hz"):
        GpPrior.load(path).mixture(QUICK_GP, dt=0.01)


def test_gp_prior_from_noisy_measurements():
    """Velocity noise 0.005 m/s makes each target's noise m sqrt(2) 0.005 / 0.02 = 0.31 N, as large
    as the wind. Over the ~1000 samples of the flight the mean of the GP's predictions has a
    standard error of about 0.31 / sqrt(100) = 0.03 N from its 100 long-term samples: within
    0.1 N (3 standard errors) of the wind on every axis, with the right sign on x and y."""
    v, log = _flight(noise=True)
    prior = learn_gp_prior(log, v.mass, mixture=QUICK_GP)
    m = prior.metrics
    f = np.array([m[f"gp_force_mean_{ax}_N"] for ax in "xyz"])
    assert np.all(np.sign(f[:2]) == np.sign(WIND[:2])), f
    np.testing.assert_allclose(f, WIND, atol=0.1)
    assert 0.2 < m["force_std_x_N"] < 0.5  # the predicted noise level


def test_gp_prior_recipe_option(sim, tmp_path):
    from aerolearn.recipes import FlightSetting, GpOptions, LabelSettings, build

    v, log = sim
    path = learn_gp_prior(log, v.mass, mixture=MixtureConfig(long_s=3.0, fit_samples=50)).save(
        tmp_path / "p.npz"
    )
    built = build(
        "gp-nmpc", FlightSetting(v), LabelSettings(gp=GpOptions(long_s=3.0, prior=str(path)))
    )
    ctrl = getattr(built.controller, "inner", built.controller)
    assert ctrl.mixture.ready


@needs_log
def test_learn_gp_cli_on_the_px4_log(tmp_path, capsys):
    out = tmp_path / "gp.npz"
    cfg = tmp_path / "mix.toml"
    cfg.write_text("long_s = 6.0\nfit_samples = 100\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LogWarning)
        code = main(
            ["learn-gp", str(ULG), "--mass", "1.5", "--config", str(cfg), "--out", str(out)]
        )
        assert code == 0
        text = capsys.readouterr().out
        assert "signal var" in text and str(out) in text
        prior = GpPrior.load(out)
        for h in prior.hypers:
            assert np.all(np.isfinite(h.lengthscales)) and np.isfinite(h.signal_var)
            assert np.isfinite(h.noise_var)
        assert prior.metrics["samples"] > 250  # the airborne 6.3 s at 50 Hz
        # without a mass: the error names the flags
        assert main(["learn-gp", str(ULG), "--out", str(out)]) == 2
    assert "--mass" in capsys.readouterr().err


def test_tune_takes_logs():
    from aerolearn.cli import build_parser

    a = build_parser().parse_args(["tune", "quad-micro", "--log", "a.ulg", "--log", "b.csv"])
    assert a.log == ["a.ulg", "b.csv"]
