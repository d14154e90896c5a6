"""Map a function over items, in-process or as Ray tasks, with deterministic per-item seeds.

Results never depend on the number of workers: every item carries its own seed, derived from the
experiment's base seed and the item's key by :func:`derive_seed`, and results come back in the order
of the items. With a ``checkpoint_dir`` every finished item is stored as it arrives, so an
interrupted study run again with the same items resumes without repeating finished work.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from aerolearn.atomic import atomic_open
from aerolearn.errors import ConfigError
from aerolearn.interfaces import ComputeTiming
from aerolearn.progress import progress_bar
from aerolearn.sim.runner import compute_timing, compute_timing_override

T = TypeVar("T")
R = TypeVar("R")


def derive_seed(base_seed: int, *keys: int | str) -> int:
    """A 63-bit seed derived from ``base_seed`` and ``keys`` (stable across processes and runs)."""
    if not isinstance(base_seed, int | np.integer) or base_seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {base_seed!r}")
    entropy = [int(base_seed)]
    for k in keys:
        if isinstance(k, str):
            entropy.extend(k.encode("utf-8"))
        else:
            entropy.append(int(k))
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)[0] >> 1)


def _ray_init(workers: int, address: str | None) -> Any:
    try:
        import ray
    except ImportError:
        raise ConfigError(
            f"running on {workers} workers (or on a cluster) needs Ray, which is not installed: "
            "pip install 'aerolearn[ray]', or use --workers 1"
        ) from None

    if not ray.is_initialized():
        if address:
            ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
        else:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                ignore_reinit_error=True,
                log_to_driver=False,
                runtime_env={"env_vars": {"PYTHONHASHSEED": "0"}},
            )
    return ray


def _compute_mode() -> str | None:
    """The computation timing an enclosing :func:`aerolearn.sim.runner.compute_timing` sets."""
    mode = compute_timing_override()
    return None if mode is None else mode.value


def _with_compute(fn: Callable[[T], R], mode: str, item: T) -> R:
    """``fn(item)`` inside ``compute_timing(mode)`` (a Ray task carries the caller's timing)."""
    with compute_timing(ComputeTiming(mode)):
        return fn(item)


class _Checkpoints:
    """Finished items of a map, one pickle per item, keyed by the function, the computation timing
    in force (:func:`aerolearn.sim.runner.compute_timing`) and the item."""

    def __init__(self, root: Path | None, fn: Callable[..., Any], mode: str | None = None):
        self.root = root
        self.tag = f"{fn.__module__}.{fn.__qualname__}".encode()
        if mode is not None:
            self.tag += f"@{mode}".encode()
        if root is not None:
            root.mkdir(parents=True, exist_ok=True)

    def _path(self, item: Any) -> Path:
        assert self.root is not None  # load and store return early without a root
        digest = hashlib.sha256(self.tag + pickle.dumps(item, protocol=4)).hexdigest()[:24]
        return self.root / f"{digest}.pkl"

    def load(self, item: Any) -> tuple[bool, Any]:
        if self.root is None:
            return False, None
        p = self._path(item)
        if not p.exists():
            return False, None
        try:
            with p.open("rb") as fh:
                return True, pickle.load(fh)
        except (OSError, pickle.UnpicklingError, EOFError):
            return False, None  # a torn file from an interruption: run the item again

    def store(self, item: Any, result: Any) -> None:
        if self.root is None:
            return
        with atomic_open(self._path(item), "wb") as fh:
            pickle.dump(result, fh, protocol=4)


def pmap(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int = 1,
    address: str | None = None,
    desc: str = "runs",
    progress: bool = True,
    checkpoint_dir: str | Path | None = None,
) -> list[R]:
    """``[fn(item) for item in items]``, in order.

    ``workers == 1`` and no ``address``: in-process, no Ray started. Otherwise each item is a Ray
    task on a local Ray with ``workers`` CPUs, or on the cluster at ``address``. ``fn`` must be a
    module-level (picklable) function. A progress bar shows finished items. With
    ``checkpoint_dir``, finished items are stored there and skipped when the map is run again.
    Inside :func:`aerolearn.sim.runner.compute_timing` (``aerolearn run --realtime``) every item
    flies with that timing, on Ray too.
    """
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    items = list(items)
    show = progress and len(items) > 1 and not os.environ.get("AEROLEARN_NO_PROGRESS")
    mode = _compute_mode()
    ckpt = _Checkpoints(Path(checkpoint_dir) if checkpoint_dir is not None else None, fn, mode)
    out: list[Any] = [None] * len(items)
    todo = []
    for i, it in enumerate(items):
        found, value = ckpt.load(it)
        if found:
            out[i] = value
        else:
            todo.append(i)
    with progress_bar(
        total=len(items), initial=len(items) - len(todo), desc=desc, unit="run", disable=not show
    ) as bar:
        if workers == 1 and not address:
            for i in todo:
                out[i] = fn(items[i])
                ckpt.store(items[i], out[i])
                bar.update(1)
            return out
        ray = _ray_init(workers, address)
        if mode is None:
            remote = ray.remote(num_cpus=1)(fn)
            refs = {remote.remote(items[i]): i for i in todo}
        else:  # the task flies with the caller's computation timing
            remote = ray.remote(num_cpus=1)(_with_compute)
            refs = {remote.remote(fn, mode, items[i]): i for i in todo}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                i = refs[r]
                out[i] = ray.get(r)
                ckpt.store(items[i], out[i])
                bar.update(1)
    return out
