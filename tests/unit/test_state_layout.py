"""Named state slices (#24.5): one definition of where each group of the 12- and 6-state lies."""

from __future__ import annotations

import numpy as np

from aerolearn.estimation.gating import FREEZE_GROUPS
from aerolearn.models import STATE_NAMES, TRANS_STATE_NAMES, to_translational
from aerolearn.models.layout import (
    ATT,
    GROUPS,
    N_STATE,
    N_TRANS,
    POS,
    RATES,
    STATE,
    TRANS,
    VEL,
    VEL_ATT,
)


def test_the_slices_name_the_models_states():
    assert len(STATE_NAMES) == N_STATE and len(TRANS_STATE_NAMES) == N_TRANS
    assert STATE_NAMES[POS] == ("x", "y", "z") == TRANS_STATE_NAMES[POS]
    assert STATE_NAMES[VEL] == ("u", "v", "w")
    assert TRANS_STATE_NAMES[VEL] == ("vx", "vy", "vz")
    assert STATE_NAMES[ATT] == ("phi", "theta", "psi")
    assert STATE_NAMES[RATES] == ("p", "q", "r")
    assert STATE_NAMES[VEL_ATT] == STATE_NAMES[VEL] + STATE_NAMES[ATT]
    assert STATE_NAMES[STATE] == STATE_NAMES and TRANS_STATE_NAMES[TRANS] == TRANS_STATE_NAMES


def test_the_groups_cover_the_state_once_in_order():
    idx = [i for s in GROUPS.values() for i in range(N_STATE)[s]]
    assert idx == list(range(N_STATE))
    # the freeze detector's groups are these groups
    assert {k: list(v) for k, v in FREEZE_GROUPS.items()} == {
        k: list(range(N_STATE)[s]) for k, s in GROUPS.items()
    }


def test_position_and_velocity_read_either_model():
    x = np.arange(12.0)
    x[ATT] = 0.0  # level: body and world velocity agree
    t = to_translational(x)
    assert np.array_equal(t[POS], x[POS]) and np.allclose(t[VEL], x[VEL])
