"""The policy's observation in C: its settings generated from the Python configuration, its reference
file, and the Python binding of ``wmpc_policy_obs.h``.

``controller_export/templates/wmpc_policy_obs.{h,c}`` compute what :mod:`wmpc_fmi.rl.observation` computes
(projection, time-sampled reference preview, raw observation). Every setting they use comes from
:func:`observation_values`, which reads them from the same objects the SIL's policy node uses: the
policy's :class:`~wmpc_fmi.rl.config.EnvOptions` (:func:`wmpc_fmi.can.policy.policy_env_options`, from
the ONNX metadata), :data:`~wmpc_fmi.rl.observation.PREVIEW_MIN_SPEED`,
:data:`~wmpc_fmi.rl.observation.PROJECT_WINDOW_M` and the preview instants
(:func:`~wmpc_fmi.rl.observation.preview_offsets`). Nothing is typed twice.
"""

from __future__ import annotations

import ctypes as C
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..can.vecu_policy import REFERENCE_COLUMNS, write_policy_reference_csv  # noqa: F401 - re-exported
from ..common.clib import DoublePtr, bind_library
from ..errors import TrackFormatError
from ..rl.observation import PREVIEW_MIN_SPEED, PROJECT_WINDOW_M, preview_offsets
from ..vehicle import SIM_DT

CONFIG_HEADER = "wmpc_policy_config.h"
#: the hand-written observation sources copied into a package
OBS_FILES = ("wmpc_policy_obs.h", "wmpc_policy_obs.c")
#: the policy's copy of the reference (one writer, beside the SIL node that hands it to the FMU)
write_reference_csv = write_policy_reference_csv


def policy_options(metadata: dict, track_name: str = "policy"):
    """The :class:`~wmpc_fmi.rl.config.EnvOptions` the SIL's policy node runs a policy with, from the
    policy file's ``wmpc.*`` metadata (:func:`wmpc_fmi.can.policy.policy_env_options`)."""
    from ..can.policy import policy_env_options

    return policy_env_options(SimpleNamespace(metadata=metadata), SimpleNamespace(name=track_name))


def observation_values(metadata: dict, obs_dim: int, onnx_name: str = "policy.onnx") -> dict[str, object]:
    """Values of the ``@key@`` placeholders of ``wmpc_policy_config.h.in``.

    Raises:
        PolicyError: the options' observation size differs from the network's ``obs_dim``.
        ConfigError: the metadata's preview or switching settings are invalid.
    """
    from ..rl.observation import PolicyError

    o = policy_options(metadata)
    if o.observation.size != obs_dim:
        raise PolicyError(f"{onnx_name}: the network takes {obs_dim} observations, its metadata "
                          f"(n_preview={o.observation.n_preview}) gives {o.observation.size}")
    offsets = preview_offsets(o.observation)
    return {
        "onnx_name": onnx_name.replace("*/", "*_/"),
        "n_preview": o.observation.n_preview,
        "lookahead": repr(float(o.observation.lookahead)),
        "offsets": ", ".join(repr(float(v)) for v in offsets),
        "min_speed": repr(float(PREVIEW_MIN_SPEED)),
        "project_window": repr(float(PROJECT_WINDOW_M)),
        "lat_fallback": repr(float(o.reward.lat_bounds[1])),
        "vel_fallback": repr(float(o.reward.vel_bounds[1])),
        "switching_time": repr(float(o.switching_time)),
        "cycle_s": repr(float(SIM_DT)),
        "switch_cycles": int(round(o.switching_time / SIM_DT)),
    }


def write_config_header(out_dir: str | Path, metadata: dict, obs_dim: int, onnx_name: str = "policy.onnx") -> Path:
    """Render ``wmpc_policy_config.h`` into ``out_dir``."""
    from .controller import render_template

    path = Path(out_dir) / CONFIG_HEADER
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_template(CONFIG_HEADER + ".in", observation_values(metadata, obs_dim, onnx_name)))
    return path


# ------------------------------------------------------------------------------------------ Python side

_REF_P = C.c_void_p
_FP = C.POINTER(C.c_float)
_SIGNATURES = {
    "wmpc_obs_reference_create": (C.c_int, [C.c_int, DoublePtr, DoublePtr, DoublePtr, DoublePtr, DoublePtr,
                                            C.c_double, C.c_int, C.POINTER(_REF_P)]),
    "wmpc_obs_reference_free": (None, [_REF_P]),
    "wmpc_obs_reference_period": (C.c_double, [_REF_P]),
    "wmpc_obs_project": (C.c_double, [_REF_P, C.c_double, C.c_double, C.c_double, C.c_double]),
    "wmpc_obs_preview": (None, [_REF_P, C.c_double, DoublePtr, DoublePtr]),
    "wmpc_obs_raw": (None, [C.c_double, C.c_double, C.c_double, DoublePtr, DoublePtr, _FP]),
    "wmpc_obs_build": (None, [_REF_P, C.c_double, C.c_double, C.c_double, C.c_int, C.c_double, C.c_double,
                              C.c_double, _FP, DoublePtr]),
}


class ObservationLibrary:
    """The C symbols of ``wmpc_policy_obs.h``, one to one (see that header)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._lib = bind_library(self, self.path, _SIGNATURES, "policy observation")


class CObservation:
    """The C observation builder on a copy of ``ref`` (a :class:`wmpc_fmi.track.Reference`), with the
    calls of :mod:`wmpc_fmi.rl.observation` it mirrors.

    Args:
        library: a library built from a policy package (it holds ``wmpc_policy_obs.c``).
        ref: the reference the policy previews.
        n_preview: the preview count the library was generated for.

    Raises:
        TrackFormatError: the C refuses the reference (non-finite values, s not increasing, too short).
    """

    def __init__(self, library: str | Path, ref, n_preview: int):
        self.lib = ObservationLibrary(library)
        self.n = int(n_preview)
        cols = [np.ascontiguousarray(getattr(ref, c), dtype=float) for c in ("s", "x", "y", "v", "yaw_rate")]
        self._cols = cols
        handle = _REF_P()
        st = self.lib.wmpc_obs_reference_create(len(cols[0]), *(c.ctypes.data_as(DoublePtr) for c in cols),
                                                float(ref.length), int(ref.closed), C.byref(handle))
        if st != 0:
            raise TrackFormatError(f"reference {ref.name}: the C observation refused it (status {st})")
        self._ref = handle

    @property
    def period(self) -> float:
        return float(self.lib.wmpc_obs_reference_period(self._ref))

    def project(self, x: float, y: float, s_hint: float, window: float) -> float:
        return float(self.lib.wmpc_obs_project(self._ref, x, y, s_hint, window))

    def sample(self, s0: float) -> tuple[np.ndarray, np.ndarray]:
        v, r = np.zeros(self.n), np.zeros(self.n)
        self.lib.wmpc_obs_preview(self._ref, s0, v.ctypes.data_as(DoublePtr), r.ctypes.data_as(DoublePtr))
        return v, r

    def build(self, x: float, y: float, v: float, s_hint: float | None, rms_lat: float,
              rms_vel: float) -> tuple[np.ndarray, float]:
        """``(raw observation (3 + 2 n,) float32, projection s [m])``; ``s_hint=None``: search the whole path."""
        obs = np.zeros(3 + 2 * self.n, np.float32)
        s = C.c_double()
        self.lib.wmpc_obs_build(self._ref, x, y, v, int(s_hint is not None), 0.0 if s_hint is None else s_hint,
                                rms_lat, rms_vel, obs.ctypes.data_as(_FP), C.byref(s))
        return obs, s.value

    def close(self) -> None:
        if self._ref:
            self.lib.wmpc_obs_reference_free(self._ref)
            self._ref = _REF_P()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
