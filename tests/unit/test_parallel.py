"""Seeds derived independently of the worker count; interrupted maps resume from checkpoints."""

import pytest

from aerolearn.errors import ConfigError
from aerolearn.parallel import derive_seed, pmap

CALLS: list[int] = []


def _square_or_fail(x: int) -> int:
    CALLS.append(x)
    if x == 3 and len(CALLS) < 10 and not getattr(_square_or_fail, "healed", False):
        raise RuntimeError("interrupted")
    return x * x


def test_derive_seed_is_stable_and_distinct():
    assert derive_seed(1, "repeat", 2) == derive_seed(1, "repeat", 2)
    seeds = {derive_seed(1, "repeat", i) for i in range(100)}
    assert len(seeds) == 100
    assert derive_seed(1, "a") != derive_seed(2, "a")
    with pytest.raises(ConfigError):
        derive_seed(-1)


def test_interrupted_map_resumes_without_repeating_finished_items(tmp_path):
    CALLS.clear()
    with pytest.raises(RuntimeError):
        pmap(_square_or_fail, [1, 2, 3, 4], checkpoint_dir=tmp_path, progress=False)
    assert CALLS == [1, 2, 3]
    _square_or_fail.healed = True
    CALLS.clear()
    assert pmap(_square_or_fail, [1, 2, 3, 4], checkpoint_dir=tmp_path, progress=False) == [
        1,
        4,
        9,
        16,
    ]
    assert CALLS == [3, 4]  # 1 and 2 came from the checkpoints
    CALLS.clear()
    assert pmap(_square_or_fail, [1, 2, 3, 4], progress=False) == [1, 4, 9, 16]
    assert CALLS == [1, 2, 3, 4]  # without a checkpoint directory nothing is reused


def test_workers_must_be_positive():
    with pytest.raises(ConfigError, match="workers"):
        pmap(abs, [1], workers=0)
