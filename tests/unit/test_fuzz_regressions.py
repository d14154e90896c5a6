"""The crashes the fuzz targets found (``make fuzz``), kept as regression tests: the config and
log loaders raise only documented errors, whatever the file holds."""

from __future__ import annotations

import io
import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from aerolearn.config import load_toml
from aerolearn.errors import ConfigError, LogFormatError
from aerolearn.log import Log

FUZZ = Path(__file__).parents[1] / "fuzz"
sys.path.insert(0, str(FUZZ))
import targets  # noqa: E402


@pytest.mark.parametrize(
    "path",
    sorted((FUZZ / "regressions").glob("*")) + sorted((FUZZ / "corpus").rglob("*.*")),
    ids=lambda p: p.name,
)
def test_fuzz_inputs_raise_only_documented_errors(path):
    data = path.read_bytes()
    if path.suffix == ".npz":
        targets.log_bytes(data)
    else:
        targets.config_bytes(data, "pid/circle")


def test_toml_that_is_not_utf8_is_a_config_error(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_bytes(b"speed = 1.0\n# \xdc\xff\n")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_toml(p)
    with pytest.raises(ConfigError, match="cannot be read"):
        load_toml(tmp_path)  # a directory


def _npz(tmp_path, **arrays) -> Path:
    p = tmp_path / "x.npz"
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    p.write_bytes(buf.getvalue())
    return p


def _valid_arrays(n=3):
    return {
        "t": np.arange(n, dtype=float),
        "state": np.zeros((n, 12)),
        "meas": np.zeros((n, 12)),
        "ref_pos": np.zeros((n, 3)),
        "ref_vel": np.zeros((n, 3)),
        "ref_yaw": np.zeros(n),
        "command": np.zeros((n, 4)),
        "actuators": np.zeros((n, 4)),
        "truth": np.zeros((n, 6)),
        "estimate": np.zeros((n, 0)),
        "__meta__": np.array(json.dumps({"label": "x"})),
    }


def test_damaged_logs_are_log_format_errors(tmp_path):
    good = _npz(tmp_path, **_valid_arrays())
    assert len(Log.load(good)) == 3
    cases = {
        "empty": b"",
        "junk": b"PK\x03\x04 not a zip",
        "npy": None,
    }
    for name, data in cases.items():
        p = tmp_path / f"{name}.npz"
        if data is None:
            np.save(p.with_suffix(".npy"), np.zeros(3))
            p = p.with_suffix(".npy")
        else:
            p.write_bytes(data)
        with pytest.raises(LogFormatError):
            Log.load(p)
    broken = [
        {k: v for k, v in _valid_arrays().items() if k != "state"},  # missing field
        _valid_arrays() | {"state": np.zeros((3, 11))},  # wrong width
        _valid_arrays() | {"t": np.zeros((3, 1))},  # wrong rank
        _valid_arrays() | {"t": np.array(["a", "b", "c"])},  # not numbers
        _valid_arrays() | {"ctrl/x": np.zeros(2)},  # column of another length
        _valid_arrays() | {"__meta__": np.array("[1, 2]")},  # meta not an object
        _valid_arrays() | {"__meta__": np.array("{not json")},
    ]
    for arrays in broken:
        with pytest.raises(LogFormatError):
            Log.load(_npz(tmp_path, **arrays))
    with pytest.raises(LogFormatError, match="no such"):
        Log.load(tmp_path / "absent.npz")
    z = tmp_path / "truncated.npz"
    z.write_bytes(good.read_bytes()[:200])
    with pytest.raises(LogFormatError):
        Log.load(z)
    assert zipfile.is_zipfile(good)
