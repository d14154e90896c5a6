"""One table layout (#24.3): the flight-log layout of ``io.tabular`` and the learning dataset's
variant share their column names, units, reader and writer; both round-trip exactly."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.errors import LogFormatError
from aerolearn.io.tabular import (
    DATASET_COLUMNS,
    DATASET_STATE_COLUMNS,
    OPTIONAL_COLUMNS,
    REQUIRED_COLUMNS,
    read_columns,
    read_table,
    write_columns,
)
from aerolearn.tuning.data import FlightDataset, load_table

SUFFIXES = [
    ".csv",
    pytest.param(
        ".parquet",
        marks=pytest.mark.skipif(
            __import__("importlib").util.find_spec("pyarrow") is None, reason="needs pyarrow"
        ),
    ),
]


def _dataset(seed: int = 0) -> FlightDataset:
    rng = np.random.default_rng(seed)
    n = (37, 53)
    return FlightDataset(
        [rng.normal(size=(k, 12)) * 10.0 ** rng.integers(-8, 4) for k in n],
        [rng.normal(size=(k, 4)) for k in n],
    )


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_columns_round_trip_bit_exactly(tmp_path, suffix):
    rng = np.random.default_rng(3)
    cols = {"a": rng.normal(size=20) * 1e-7, "b": np.arange(20.0), "c": rng.normal(size=20) * 1e9}
    back = read_columns(write_columns(tmp_path / f"t{suffix}", cols))
    assert list(back) == list(cols)
    for k, v in cols.items():
        assert np.array_equal(back[k], v)


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_the_dataset_table_round_trips_bit_exactly(tmp_path, suffix):
    ds = _dataset()
    path = ds.to_table(tmp_path / f"ds{suffix}")
    back = load_table(path, rate_hz=ds.rate_hz)
    assert back.hash() == ds.hash()  # every array identical, not just close
    cols = read_columns(path)
    assert list(cols) == ["flight", "t", *DATASET_COLUMNS]
    assert np.array_equal(cols["t"][:37], np.arange(37) / 50.0)


def test_the_dataset_variant_shares_the_flight_layouts_names():
    # position, attitude, rates and the attitude command are the same columns in both layouts;
    # the velocity frame and the thrust unit differ and so do their names
    shared = set(DATASET_COLUMNS) & set(REQUIRED_COLUMNS)
    assert shared == {"x", "y", "z", "phi", "theta", "psi", "p", "q", "r"} | {
        "cmd_phi",
        "cmd_theta",
        "cmd_psi",
        "cmd_thrust",
    }
    assert DATASET_STATE_COLUMNS[3:6] == ("u", "v", "w")
    assert not {"u", "v", "w"} & set(REQUIRED_COLUMNS + OPTIONAL_COLUMNS)


def test_the_dataset_reader_ignores_extra_columns_and_names_missing_ones(tmp_path):
    ds = _dataset()
    cols = read_columns(ds.to_table(tmp_path / "ds.csv"))
    cols["vx"] = np.zeros(len(cols["x"]))
    back = load_table(write_columns(tmp_path / "extra.csv", cols))
    assert back.hash() == ds.hash()
    del cols["w"]
    with pytest.raises(LogFormatError, match=r"missing column\(s\) w"):
        load_table(write_columns(tmp_path / "missing.csv", cols))
    with pytest.raises(LogFormatError, match="no such file"):
        load_table(tmp_path / "absent.csv")


def test_one_reader_for_both_layouts_names_a_bad_value(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("x,y\n1,2\n3,oops\n")
    with pytest.raises(LogFormatError, match="column y"):
        load_table(p)
    with pytest.raises(LogFormatError, match="column y"):
        read_table(p)
