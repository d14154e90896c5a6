"""Level studies: seeded flights over a grid of levels x run labels x repeats, on Ray.

Both chapters' statistics (payload-drop and wind levels) fly the same grid: repeat ``r`` of level
``i`` gets the seed ``derive_seed(base, "level", i, "repeat", r)`` for every run label, so each
label meets the identical disturbance realisation, and results do not depend on the number of
workers. Finished flights are checkpointed (``ctx.checkpoint_dir``), so an interrupted study resumes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from aerolearn.experiments.base import RunContext
from aerolearn.parallel import derive_seed, pmap


def level_grid(
    fn: Callable[[Any], Any],
    n_levels: int,
    labels: Sequence[str],
    repeats: int,
    ctx: RunContext,
    make_item: Callable[[int, str, int], Any],
    desc: str,
) -> list[dict[str, list[Any]]]:
    """``fn(make_item(level, label, seed))`` over the grid; returns ``[level][label] -> [repeat]``.

    ``fn`` must be a module-level function (it may run as a Ray task) and ``make_item`` builds the
    picklable job of one flight.
    """
    keys, items = [], []
    for i in range(n_levels):
        for r in range(repeats):
            seed = derive_seed(ctx.seed, "level", i, "repeat", r)
            for label in labels:
                keys.append((i, label))
                items.append(make_item(i, label, seed))
    results = pmap(
        fn,
        items,
        workers=ctx.workers,
        address=ctx.address,
        desc=desc,
        progress=ctx.progress,
        checkpoint_dir=ctx.checkpoint_dir,
    )
    table: list[dict[str, list[Any]]] = [{label: [] for label in labels} for _ in range(n_levels)]
    for (i, label), res in zip(keys, results, strict=True):
        table[i][label].append(res)
    return table
