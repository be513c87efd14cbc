"""The weights-varying NMPC as a gymnasium environment (paper, section V): :class:`WmpcEnv` is
:class:`~wmpc_fmi.rl.switching.SwitchingLoop` (one step = one switching interval with ``catalog[action]``)
with gymnasium's ``Discrete``/``Box`` spaces and seeding. Needs the [rl] extra (gymnasium).

Use :func:`gymnasium.make` with :data:`ENV_ID` (registered when this module is imported, e.g. by
``from wmpc_fmi.rl import WmpcEnv``) or build :class:`WmpcEnv` directly; one controller and one plant are
built per environment (on the first ``reset``) and reused across resets and tracks (the controller's C
context is renewed per episode, see :meth:`SwitchingLoop._select_track`).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..mpc.catalog import Catalog
from .config import EnvOptions
from .observation import observation_bounds
from .switching import Interval, SwitchingLoop, default_catalog, resolve_catalog

__all__ = ["ENV_ID", "Interval", "WmpcEnv", "default_catalog", "resolve_catalog"]

#: gymnasium id (registered on import of this module).
ENV_ID = "wmpc_fmi/WeightsVaryingNMPC-v0"


class WmpcEnv(SwitchingLoop, gym.Env):
    """Weights-varying NMPC environment: Discrete(len(catalog)) actions, Box observations in [-1, 1].

    Args:
        options: environment options (tracks, switching time, episode length, observation, reward).
        catalog: the weight-set catalog (a :class:`Catalog`, a file, or ``None`` for
            :func:`~wmpc_fmi.rl.switching.default_catalog`).
        references: already loaded references to use instead of ``options.tracks``.
        render_mode: unused (no rendering); accepted for gymnasium's ``make``.

    Raises:
        ConfigError: a track cannot be loaded.
        ParameterError: the catalog file is invalid.

    Example:
        >>> env = WmpcEnv(EnvOptions(tracks=("oval",)))
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(0)
    """

    metadata = {"render_modes": []}

    def __init__(self, options: EnvOptions | None = None, catalog: Catalog | str | Path | None = None, *,
                 references=None, render_mode: str | None = None, perturb=None):
        SwitchingLoop.__init__(self, options, catalog, references=references, perturb=perturb)
        self.action_space = spaces.Discrete(self.n_actions)
        low, high = observation_bounds(self.options.observation)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.render_mode = render_mode

    def _seeded(self, seed: int | None) -> np.random.Generator:
        """gymnasium's seeding (``Env.reset(seed=...)``, then ``np_random``)."""
        gym.Env.reset(self, seed=seed)
        return self.np_random


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="wmpc_fmi.rl.env:WmpcEnv")
