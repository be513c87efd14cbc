"""Learning-rate schedule of the paper's PPO table: from α_i = 0.005 to α_f = 0.0001 with decay 0.4.

The authors' "adaptive" schedule is named by these three numbers only; this module defines it as a
normalised exponential decay in the fraction of training done ``f = 1 - progress_remaining``:

    α(f) = α_f + (α_i - α_f) · (exp(-f / d) - exp(-1 / d)) / (1 - exp(-1 / d)),

so ``α(0) = α_i``, ``α(1) = α_f`` exactly, and ``d`` (0.4) sets how early the rate falls
(with d = 0.4 about 70% of the drop happens in the first 40% of training).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ConfigError


@dataclass(frozen=True)
class AdaptiveSchedule:
    """Callable schedule ``progress_remaining (1 -> 0) -> learning rate`` (picklable, for SB3).

    Attributes:
        initial: α_i. final: α_f. decay: d > 0.
        start, end: the part of the whole run that one ``learn`` call covers, as fractions of training
            done, so a resumed run continues the curve instead of restarting it (default 0 -> 1).
    """

    initial: float = 0.005
    final: float = 0.0001
    decay: float = 0.4
    start: float = 0.0
    end: float = 1.0

    def __post_init__(self):
        if not (0 < self.final <= self.initial and self.decay > 0 and 0 <= self.start <= self.end <= 1):
            raise ConfigError(f"AdaptiveSchedule: need 0 < final <= initial, decay > 0, 0 <= start <= end <= 1; got {self}")

    def at(self, done: float) -> float:
        """α at fraction ``done`` in [0, 1] of the whole run."""
        f = min(max(float(done), 0.0), 1.0)
        e1 = math.exp(-1.0 / self.decay)
        w = (math.exp(-f / self.decay) - e1) / (1.0 - e1)
        return self.final + (self.initial - self.final) * w

    def __call__(self, progress_remaining: float) -> float:
        done = self.start + (1.0 - float(progress_remaining)) * (self.end - self.start)
        return self.at(done)

    def segment(self, done_steps: int, target_steps: int) -> AdaptiveSchedule:
        """The schedule for a ``learn`` call that goes from ``done_steps`` to ``target_steps`` of the run."""
        total = max(int(target_steps), 1)
        return AdaptiveSchedule(self.initial, self.final, self.decay, min(done_steps / total, 1.0), 1.0)
