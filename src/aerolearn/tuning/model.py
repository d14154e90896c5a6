"""The five-lane DNN robot model of thesis Fig. 6.1, its training, and the DNN plant.

Input at sample ``k``: the last ``window`` (40 = 0.8 s at 50 Hz) samples of the 12-state and of the
4 high-level commands (command ``k`` is the one applied from ``k`` to ``k + 1``). Lanes 1–4 take
position, linear velocity, attitude and angular velocity (each ``window x 3``) through two
16-unit layers; their concatenation passes two 32-unit layers; lane 5 takes the commands
(``window x 4``) through two 32-unit layers; both join in a 32-unit layer followed by the linear
12-unit output. ReLU everywhere but the output. Output: the 12-state at ``k + 1``.

Choices of aerolearn (not in the thesis): positions enter relative to the current position (the
model does not depend on where in the room it flies), and the network's 12 outputs are the
normalized increment ``x_{k+1} - x_k`` (the model returns ``x_k`` plus the de-normalized increment,
i.e. the next state). Inputs and increments are standardized with statistics of the training set,
stored in the checkpoint with the dataset's hash.

torch is imported only inside this module's functions. The DNN plant runs the trained network in
numpy (:class:`NumpyNetwork`, identical to the torch forward), a few tens of microseconds a step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import atomic_open
from aerolearn.config import require
from aerolearn.models.layout import ATT, POS, RATES, STATE, VEL, VEL_ATT
from aerolearn.tuning.data import FlightDataset
from aerolearn.tuning.grading import world_velocity, world_velocity_row

LANES = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12))


def windows(dataset: FlightDataset, window: int) -> tuple[np.ndarray, np.ndarray]:
    """All (input, target) pairs of a dataset.

    Returns
    -------
    inputs : (m, window, 16) raw windows ``[state, command]`` with positions relative to the
        window's last position
    targets : (m, 12) increments ``x_{k+1} - x_k`` (units of the states)
    """
    xs, ys = [], []
    for s, c in zip(dataset.states, dataset.commands, strict=True):
        n = s.shape[0]
        if n <= window:
            continue
        sc = np.hstack([s, c])
        idx = np.arange(window - 1, n - 1)
        win = np.stack([sc[k - window + 1 : k + 1] for k in idx])
        win[:, :, POS] -= win[:, -1:, POS]
        xs.append(win)
        ys.append(s[idx + 1] - s[idx])
    if not xs:
        raise ValueError(f"no flight is longer than the window ({window} samples)")
    return np.concatenate(xs), np.concatenate(ys)


@dataclass(frozen=True)
class Normalization:
    """Standardization of inputs (per channel) and increments.

    Attributes
    ----------
    in_mean, in_std : (16,) per-channel statistics of the input windows (state units, rad, N)
    out_mean, out_std : (12,) statistics of the increments (state units)
    """

    in_mean: tuple[float, ...]
    in_std: tuple[float, ...]
    out_mean: tuple[float, ...]
    out_std: tuple[float, ...]

    @classmethod
    def fit(cls, inputs: np.ndarray, targets: np.ndarray) -> Normalization:
        """Statistics of ``inputs`` (m, window, 16) and ``targets`` (m, 12); std floored at 1e-6."""
        flat = inputs.reshape(-1, inputs.shape[-1])
        return cls(
            tuple(flat.mean(0)),
            tuple(np.maximum(flat.std(0), 1e-6)),
            tuple(targets.mean(0)),
            tuple(np.maximum(targets.std(0), 1e-6)),
        )

    def encode(self, inputs: np.ndarray) -> np.ndarray:
        """Standardize input windows (..., window, 16)."""
        return (inputs - np.asarray(self.in_mean)) / np.asarray(self.in_std)

    def decode_inputs(self, z: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`encode`."""
        return z * np.asarray(self.in_std) + np.asarray(self.in_mean)

    def encode_target(self, y: np.ndarray) -> np.ndarray:
        """Standardize increments (..., 12)."""
        return (y - np.asarray(self.out_mean)) / np.asarray(self.out_std)

    def decode_target(self, z: np.ndarray) -> np.ndarray:
        """Increments from standardized network outputs (..., 12) (state units)."""
        return z * np.asarray(self.out_std) + np.asarray(self.out_mean)


def split_lanes(z: np.ndarray) -> list[np.ndarray]:
    """The five lanes of standardized windows (b, window, 16): four (b, 3 window) and (b, 4 window)."""
    b = z.shape[0]
    lanes = [z[:, :, s].reshape(b, -1) for s in LANES]
    lanes.append(z[:, :, 12:16].reshape(b, -1))
    return lanes


def build_network(window: int = 40) -> Any:
    """The torch module of Fig. 6.1 (input: the five lanes of :func:`split_lanes`)."""
    import torch
    from torch import nn

    class FiveLane(nn.Module):
        """Five-lane network of thesis Fig. 6.1."""

        def __init__(self) -> None:
            super().__init__()

            def mlp(n_in: int, n: int) -> nn.Sequential:
                return nn.Sequential(nn.Linear(n_in, n), nn.ReLU(), nn.Linear(n, n), nn.ReLU())

            self.lanes = nn.ModuleList([mlp(3 * window, 16) for _ in range(4)])
            self.state_join = mlp(64, 32)
            self.controls = mlp(4 * window, 32)
            self.join = nn.Sequential(nn.Linear(64, 32), nn.ReLU())
            self.out = nn.Linear(32, 12)

        def forward(self, pos, vel, att, rate, ctrl):
            h = torch.cat([f(x) for f, x in zip(self.lanes, (pos, vel, att, rate), strict=True)], 1)
            h = torch.cat([self.state_join(h), self.controls(ctrl)], 1)
            return self.out(self.join(h))

    return FiveLane()


class NumpyNetwork:
    """The trained network evaluated in numpy (same arithmetic as the torch forward)."""

    def __init__(self, state_dict: dict[str, Any]) -> None:
        self.p = {
            k: np.asarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v, float)
            for k, v in state_dict.items()
        }

    def _lin(self, name: str, x: np.ndarray) -> np.ndarray:
        return x @ self.p[f"{name}.weight"].T + self.p[f"{name}.bias"]

    def _mlp(self, name: str, x: np.ndarray) -> np.ndarray:
        h = np.maximum(self._lin(f"{name}.0", x), 0.0)
        return np.maximum(self._lin(f"{name}.2", h), 0.0)

    def __call__(self, lanes: list[np.ndarray]) -> np.ndarray:
        """Standardized outputs (b, 12) of the five lanes."""
        h = np.concatenate([self._mlp(f"lanes.{i}", lanes[i]) for i in range(4)], axis=1)
        h = np.concatenate([self._mlp("state_join", h), self._mlp("controls", lanes[4])], axis=1)
        return self._lin("out", np.maximum(self._lin("join.0", h), 0.0))


@dataclass(frozen=True)
class TrainConfig:
    """Training of the DNN model.

    Attributes
    ----------
    window : input samples (thesis 40 = 0.8 s at 50 Hz)
    val_fraction : share of flights held out for validation
    batch_size : samples per Adam step; lr : Adam learning rate (torch default 1e-3)
    max_epochs : epoch limit; patience : epochs without validation improvement before stopping
    seed : seed of the split, the initialization and the batches
    """

    window: int = 40
    val_fraction: float = 0.2
    batch_size: int = 256
    lr: float = 1e-3
    max_epochs: int = 200
    patience: int = 15
    seed: int = 0

    def __post_init__(self) -> None:
        require(self.window >= 1, "window", "must be >= 1")
        require(0 < self.val_fraction < 1, "val_fraction", "must be in (0, 1)")
        require(self.batch_size >= 1, "batch_size", "must be >= 1")
        require(self.lr > 0, "lr", "must be positive")
        require(self.max_epochs >= 1 and self.patience >= 1, "max_epochs", "must be >= 1")


class ModelProvenanceWarning(UserWarning):
    """A DNN checkpoint was trained in another world (vehicle or plant profile) than the one it
    is asked to stand for, or it does not say which."""


def provenance_mismatch(provenance: dict[str, str], vehicle: str, profile: str) -> str | None:
    """Why a checkpoint with ``provenance`` does not stand for ``vehicle`` flown on ``profile``
    (a plant profile's name), or None when it does. Only flight-trained checkpoints name their
    world; one trained from a table or logs is the user's to judge (None)."""
    if not provenance:
        return "its provenance is not recorded (a checkpoint from before it was)"
    if provenance.get("source") != "flights":
        return None
    got = (provenance.get("vehicle"), provenance.get("profile"))
    if got != (vehicle, profile):
        return f"it was trained on {got[0]} in the {got[1]!r} world, not {vehicle} in {profile!r}"
    return None


@dataclass
class DnnModel:
    """A trained DNN robot model.

    Attributes
    ----------
    state_dict : torch parameters (tensors or arrays)
    norm : input/output standardization
    window : input samples; rate_hz : sample rate, Hz
    dataset_hash : SHA-256 of the training dataset
    history : per-epoch ``train_loss``/``val_loss`` (standardized MSE)
    metrics : one-step and open-loop errors on the validation flights (see :func:`evaluate_model`)
        and the zero-order-hold baseline's (:func:`zero_order_hold_errors`)
    kinematic_position : integrate the next position from the current and predicted world
        velocities (trapezoidal) instead of using the network's position output; the network's
        small position-increment bias otherwise acts as a phantom velocity that the NMPC, which
        has no integral action, turns into steady-state offsets in closed loop
    provenance : where the training data came from, as text (``source``: ``flights``, ``csv`` or
        ``logs``; for flights the ``vehicle``, the plant ``profile``, ``flights``, ``duration_s``
        and ``seed``; the ``aerolearn`` version that trained it); empty for a checkpoint written
        before it was recorded
    """

    state_dict: dict[str, Any]
    norm: Normalization
    window: int = 40
    rate_hz: float = 50.0
    dataset_hash: str = ""
    history: dict[str, list[float]] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    kinematic_position: bool = True
    provenance: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.numpy = NumpyNetwork(self.state_dict)

    def predict(self, raw_windows: np.ndarray) -> np.ndarray:
        """Next 12-states (b, 12) of raw windows (b, window, 16) with absolute positions."""
        w = np.array(raw_windows, dtype=float)
        cur = w[:, -1, STATE].copy()
        w[:, :, POS] -= w[:, -1:, POS]
        out = self.numpy(split_lanes(self.norm.encode(w)))
        nxt = cur + self.norm.decode_target(out)
        if self.kinematic_position:
            v = 0.5 * (world_velocity(cur) + world_velocity(nxt))
            nxt[:, POS] = cur[:, POS] + v / self.rate_hz
        return nxt

    def save(self, path: str | Path) -> None:
        """Write a checkpoint (torch file with the weights, normalization, hash, history and
        provenance)."""
        import torch

        with atomic_open(path, "wb") as fh:
            torch.save(
                {
                    "state_dict": {
                        k: torch.as_tensor(np.asarray(v)) for k, v in self.numpy.p.items()
                    },
                    "norm": {k: [float(a) for a in v] for k, v in asdict(self.norm).items()},
                    "window": self.window,
                    "rate_hz": self.rate_hz,
                    "dataset_hash": self.dataset_hash,
                    "history": {k: [float(a) for a in v] for k, v in self.history.items()},
                    "metrics": {k: float(v) for k, v in self.metrics.items()},
                    "kinematic_position": self.kinematic_position,
                    "provenance": {k: str(v) for k, v in self.provenance.items()},
                },
                fh,
            )

    @classmethod
    def load(cls, path: str | Path) -> DnnModel:
        """Read a checkpoint written by :meth:`save`."""
        import torch

        ck = torch.load(Path(path), map_location="cpu", weights_only=True)
        return cls(
            {k: v.numpy() for k, v in ck["state_dict"].items()},
            Normalization(**{k: tuple(v) for k, v in ck["norm"].items()}),
            int(ck["window"]),
            float(ck["rate_hz"]),
            str(ck["dataset_hash"]),
            dict(ck["history"]),
            dict(ck["metrics"]),
            bool(ck.get("kinematic_position", True)),
            {str(k): str(v) for k, v in ck.get("provenance", {}).items()},
        )


def train_model(
    dataset: FlightDataset, config: TrainConfig | None = None, progress: bool = True
) -> DnnModel:
    """Train the Fig. 6.1 network with Adam on a flight split, with early stopping.

    The validation loss (standardized MSE on held-out flights) picks the best epoch; training stops
    after ``patience`` epochs without improvement. The returned model carries the open-loop and
    one-step errors on the validation flights (:func:`evaluate_model`).
    """
    import torch
    from tqdm.auto import tqdm

    cfg = config or TrainConfig()
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    train, val = dataset.split(cfg.val_fraction, cfg.seed)
    xtr, ytr = windows(train, cfg.window)
    xva, yva = windows(val, cfg.window)
    norm = Normalization.fit(xtr, ytr)

    def tensors(x: np.ndarray, y: np.ndarray) -> tuple[list[Any], Any]:
        lanes = [torch.as_tensor(a, dtype=torch.float32) for a in split_lanes(norm.encode(x))]
        return lanes, torch.as_tensor(norm.encode_target(y), dtype=torch.float32)

    ltr, ttr = tensors(xtr, ytr)
    lva, tva = tensors(xva, yva)
    net = build_network(cfg.window)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed)
    best, best_state, since = math.inf, None, 0
    hist: dict[str, list[float]] = {"train_loss": [], "val_loss": []}
    bar = tqdm(range(cfg.max_epochs), desc="train", disable=not progress, leave=False)
    for _ in bar:
        net.train()
        perm = torch.randperm(ttr.shape[0], generator=gen)
        tot = 0.0
        for i in range(0, perm.numel(), cfg.batch_size):
            b = perm[i : i + cfg.batch_size]
            opt.zero_grad()
            loss = torch.mean((net(*[a[b] for a in ltr]) - ttr[b]) ** 2)
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * b.numel()
        net.eval()
        with torch.no_grad():
            vl = float(torch.mean((net(*lva) - tva) ** 2))
        hist["train_loss"].append(tot / ttr.shape[0])
        hist["val_loss"].append(vl)
        bar.set_postfix(train=f"{hist['train_loss'][-1]:.4f}", val=f"{vl:.4f}")
        if vl < best - 1e-6:
            best, since = vl, 0
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        else:
            since += 1
            if since >= cfg.patience:
                break
    bar.close()
    model = DnnModel(
        best_state or net.state_dict(), norm, cfg.window, dataset.rate_hz, dataset.hash(), hist
    )
    model.metrics = evaluate_model(model, val)
    model.metrics.update(zero_order_hold_errors(val, cfg.window))
    model.metrics["epochs"] = float(len(hist["val_loss"]))
    model.metrics["train_samples"] = float(ttr.shape[0])
    model.metrics["val_samples"] = float(tva.shape[0])
    return model


def open_loop(
    model: DnnModel, states: np.ndarray, commands: np.ndarray, start: int, steps: int
) -> np.ndarray:
    """Roll the model ``steps`` samples from ``start`` with the recorded commands.

    Returns (steps + 1, 12) predicted states from sample ``start`` (the recorded one) on.
    """
    w = model.window
    buf = np.hstack([states[start - w + 1 : start + 1], commands[start - w + 1 : start + 1]])
    out = [states[start].copy()]
    for k in range(steps):
        nxt = model.predict(buf[None])[0]
        buf = np.roll(buf, -1, axis=0)
        buf[-1, STATE] = nxt
        buf[-1, 12:16] = commands[start + k + 1]
        out.append(nxt)
    return np.array(out)


def evaluate_model(
    model: DnnModel, dataset: FlightDataset, horizon_s: float = 2.0, stride: int = 25
) -> dict[str, float]:
    """One-step and open-loop errors of ``model`` on ``dataset``.

    Returns
    -------
    dict with ``one_step_pos_rmse`` (m), ``one_step_vel_rmse`` (m/s), ``one_step_att_rmse``
    (rad), ``one_step_rate_rmse`` (rad/s), ``open_loop_pos_err_2s`` (mean Euclidean position
    error after ``horizon_s``, m), ``open_loop_pos_err_2s_p90`` (90th percentile, m) and
    ``open_loop_pos_mean_err_2s`` (mean over the horizon, m), from start points every ``stride``
    samples.
    """
    x, y = windows(dataset, model.window)
    pred = model.predict(x)
    # ``windows`` made positions relative; the increment does not depend on the origin
    cur = x[:, -1, STATE]
    err = pred - (cur + y)
    rm = np.sqrt(np.mean(err**2, axis=0))
    h = round(horizon_s * model.rate_hz)
    fin, mean = [], []
    for s, c in zip(dataset.states, dataset.commands, strict=True):
        for k in range(model.window - 1, s.shape[0] - h - 1, stride):
            ol = open_loop(model, s, c, k, h)
            e = np.linalg.norm(ol[:, POS] - s[k : k + h + 1, POS], axis=1)
            fin.append(e[-1])
            mean.append(e.mean())
    return {
        "one_step_pos_rmse": float(np.sqrt(np.mean(rm[POS] ** 2))),
        "one_step_vel_rmse": float(np.sqrt(np.mean(rm[VEL] ** 2))),
        "one_step_att_rmse": float(np.sqrt(np.mean(rm[ATT] ** 2))),
        "one_step_rate_rmse": float(np.sqrt(np.mean(rm[RATES] ** 2))),
        "open_loop_pos_err_2s": float(np.mean(fin)) if fin else math.nan,
        "open_loop_pos_err_2s_p90": float(np.percentile(fin, 90)) if fin else math.nan,
        "open_loop_pos_mean_err_2s": float(np.mean(mean)) if mean else math.nan,
    }


def zero_order_hold_errors(dataset: FlightDataset, window: int) -> dict[str, float]:
    """One-step errors of the zero-order-hold baseline ``x_{k+1} = x_k`` on ``dataset``.

    The same samples and keys as the one-step part of :func:`evaluate_model`, prefixed ``zoh_``
    (m, m/s, rad, rad/s): the RMS of the state increments. A model that learned anything from
    correctly aligned data beats it.
    """
    _, y = windows(dataset, window)
    rm = np.sqrt(np.mean(y**2, axis=0))
    out = {}
    for name, sl in zip(("pos", "vel", "att", "rate"), LANES, strict=True):
        out[f"zoh_one_step_{name}_rmse"] = float(np.sqrt(np.mean(rm[sl] ** 2)))
    return out


class DnnPlant:
    """The DNN model as a 50 Hz plant (:class:`~aerolearn.tuning.episodes.ModelPlant`).

    :meth:`step` is :meth:`DnnModel.predict` on one window, without its batch overhead: the
    network sees the same arrays, the window shifts in place, and the world velocity of the
    current state is the one computed for it as the previous step's next state.

    Parameters
    ----------
    model : trained model
    """

    def __init__(self, model: DnnModel) -> None:
        self.model = model
        self.dt = 1.0 / model.rate_hz
        self.buf = np.zeros((model.window, 16))
        self._mean = np.asarray(model.norm.in_mean, float)
        self._std = np.asarray(model.norm.in_std, float)
        self._out_mean = np.asarray(model.norm.out_mean, float)
        self._out_std = np.asarray(model.norm.out_std, float)
        self._v_key = np.full(6, np.nan)
        self._v = np.zeros(3)

    def reset(self, x0: np.ndarray, u0: np.ndarray) -> None:
        """Start at rest in ``x0`` with ``u0`` held over the past window."""
        self.buf[:, STATE] = np.asarray(x0, float)
        self.buf[:, 12:16] = np.asarray(u0, float)

    def _world_velocity(self, x: np.ndarray) -> np.ndarray:
        # the cached value is reused only for the very state it was computed for (a caller may
        # have written the window itself)
        if not np.array_equal(x[VEL_ATT], self._v_key):
            self._v_key = x[VEL_ATT].copy()
            self._v = world_velocity_row(x)
        return self._v

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` (rad, rad, rad, N) for one interval; the next 12-state."""
        m, buf = self.model, self.buf
        buf[-1, 12:16] = u
        cur = buf[-1, STATE].copy()
        w = buf.copy()
        w[:, POS] -= cur[POS]
        z = ((w - self._mean) / self._std)[None]
        out = m.numpy(split_lanes(z))[0]
        nxt = cur + (out * self._out_std + self._out_mean)
        if m.kinematic_position:
            vc = self._world_velocity(cur)
            vn = world_velocity_row(nxt)
            nxt[POS] = cur[POS] + 0.5 * (vc + vn) / m.rate_hz
            self._v_key, self._v = nxt[VEL_ATT].copy(), vn
        buf[:-1] = buf[1:]
        buf[-1, STATE] = nxt
        buf[-1, 12:16] = u
        return nxt.copy()
