"""Reward, learning-rate schedule and hypervolume: pure functions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmpc_fmi.errors import ConfigError
from wmpc_fmi.rl import RewardOptions, mog_reward
from wmpc_fmi.rl.pareto import dominated_by, exclusive_hypervolume, hypervolume_2d, pareto_mask
from wmpc_fmi.rl.schedule import AdaptiveSchedule


def test_reward_peak_and_formula():
    assert mog_reward(0.0, 0.0) == pytest.approx(1.0)
    # z_lat = 0.1 / 0.4 = 0.25, z_vel = 0.5 / 1.0 = 0.5 (paper's bounds and widths)
    expected = math.exp(-(0.25 ** 2 / (2 * 0.1 ** 2) + 0.5 ** 2 / (2 * 0.5 ** 2)))
    assert mog_reward(0.1, 0.5) == pytest.approx(expected)
    assert mog_reward(0.0, 0.0, RewardOptions(amplitude=2.0)) == pytest.approx(2.0)


def test_reward_clips_to_bounds():
    assert mog_reward(5.0, 0.0) == pytest.approx(mog_reward(0.4, 0.0))
    assert mog_reward(0.0, 9.0) == pytest.approx(mog_reward(0.0, 1.0))
    assert mog_reward(float("nan"), 0.0) == pytest.approx(mog_reward(0.4, 0.0))


def test_reward_options_validated():
    with pytest.raises(ConfigError, match="sigma_lat"):
        RewardOptions(sigma_lat=0.0)
    with pytest.raises(ConfigError, match="lat_bounds"):
        RewardOptions(lat_bounds=(0.4, 0.1))


def test_schedule_endpoints_and_monotone():
    s = AdaptiveSchedule(0.005, 0.0001, 0.4)
    assert s(1.0) == pytest.approx(0.005)
    assert s(0.0) == pytest.approx(0.0001)
    vals = [s(p) for p in np.linspace(1, 0, 21)]
    assert all(a >= b for a, b in zip(vals, vals[1:]))
    # a resumed segment continues the curve
    seg = s.segment(500, 1000)
    assert seg(1.0) == pytest.approx(s.at(0.5))
    assert seg(0.0) == pytest.approx(0.0001)
    with pytest.raises(ConfigError):
        AdaptiveSchedule(0.001, 0.01, 0.4)


def test_hypervolume_2d():
    Y = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [3.0, 3.0]])
    # staircase: (4-1)*(4-3) + (4-2)*(3-2) + (4-3)*(2-1) = 3 + 2 + 1
    assert hypervolume_2d(Y, [4, 4]) == pytest.approx(6.0)
    assert list(pareto_mask(Y)) == [True, True, True, False]
    # with (1.5, 1.5): 0.5*1 + 1.5*2.5 + 1*3 = 7.25 against 6 (point (3, 3) is dominated)
    assert exclusive_hypervolume([1.5, 1.5], Y, [4, 4]) == pytest.approx(1.25)
    assert exclusive_hypervolume([3.5, 3.5], Y, [4, 4]) == 0.0
    assert list(dominated_by([3.5, 3.5], Y)) == [0, 1, 2, 3]
    assert hypervolume_2d(np.array([[5.0, 5.0]]), [4, 4]) == 0.0
