"""Closed-loop simulation: plants, laps and metrics."""

from .lap import ClosedLoop, LapLog, StopRule, run_lap, state_on_reference
from .metrics import summarize
from .plant import CasadiPlant, Plant, make_plant

__all__ = ["CasadiPlant", "ClosedLoop", "LapLog", "Plant", "StopRule", "make_plant", "run_lap",
           "state_on_reference", "summarize"]
