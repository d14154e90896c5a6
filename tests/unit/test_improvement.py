"""experiments.metrics.improvement_pct: the one improvement figure of the reports."""

from __future__ import annotations

import numpy as np

from aerolearn.experiments.flight import improvement
from aerolearn.experiments.metrics import improvement_pct


def test_a_halved_error_is_a_fifty_percent_improvement_and_a_doubled_one_minus_hundred():
    assert improvement_pct(0.4, 0.2) == 50.0
    assert improvement_pct(0.2, 0.4) == -100.0


def test_no_figure_without_both_values_or_a_positive_base():
    assert improvement_pct(None, 0.1) is None
    assert improvement_pct(0.1, None) is None
    assert improvement_pct(0.0, 0.1) is None


def test_a_grid_is_taken_elementwise():
    base = np.array([[1.0, 2.0], [4.0, np.nan]])
    learned = np.array([[0.5, 3.0], [1.0, 1.0]])
    got = improvement_pct(base, learned)
    np.testing.assert_array_equal(got[:, 0], [50.0, 75.0])
    assert got[0, 1] == -50.0 and np.isnan(got[1, 1])


def test_the_runs_table_form_gives_the_difference_and_the_percentage():
    runs = {"nmpc": {"e": 0.5}, "nmpc-nmhe": {"e": 0.4}, "gp-nmpc": {"e": None}}
    diff, pct = improvement(runs, "e", "nmpc", "nmpc-nmhe")
    assert abs(diff - 0.1) < 1e-15 and abs(pct - 20.0) < 1e-12
    assert improvement(runs, "e", "nmpc", "gp-nmpc") is None  # the learned label raised
    assert improvement(runs, "e", "nmpc", "flc") is None  # it did not run
