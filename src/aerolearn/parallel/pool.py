"""Map a function over items, in-process or as Ray tasks, with deterministic per-item seeds.

Results never depend on the number of workers: every item carries its own seed, derived from the
experiment's base seed and the item's key by :func:`derive_seed`, and results come back in the order
of the items.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from tqdm.auto import tqdm

from aerolearn.errors import ConfigError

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
    import ray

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


def pmap(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int = 1,
    address: str | None = None,
    desc: str = "runs",
    progress: bool = True,
) -> list[R]:
    """``[fn(item) for item in items]``, in order.

    ``workers == 1`` and no ``address``: in-process, no Ray started. Otherwise each item is a Ray
    task on a local Ray with ``workers`` CPUs, or on the cluster at ``address``. ``fn`` must be a
    module-level (picklable) function. A progress bar shows finished items.
    """
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    items = list(items)
    show = progress and len(items) > 1 and not os.environ.get("AEROLEARN_NO_PROGRESS")
    if workers == 1 and not address:
        return [fn(it) for it in tqdm(items, desc=desc, disable=not show)]
    ray = _ray_init(workers, address)
    remote = ray.remote(num_cpus=1)(fn)
    refs = [remote.remote(it) for it in items]
    index = {r: i for i, r in enumerate(refs)}
    out: list[Any] = [None] * len(refs)
    pending = list(refs)
    with tqdm(total=len(refs), desc=desc, disable=not show) as bar:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                out[index[r]] = ray.get(r)
                bar.update(1)
    return out
