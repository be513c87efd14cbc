"""Plant perturbations: a plant that is not the NMPC's model, as data.

One file format (YAML or JSON) says how the plant differs from the controller's model::

    mu_scale: 0.8        # friction of both axles (or mu_f_scale / mu_r_scale)
    mass_scale: 1.15     # mass and yaw inertia
    delay_s: 0.08        # pure delay on both commands, or {accel: .., steer: ..}
    lag_s: 0.10          # first-order lag time constant on both commands, or {accel: .., steer: ..}
    noise: {pos_m: 0.02, yaw_rad: 0.0035, vel_mps: 0.05, yaw_rate_rps: 0.0035, seed: 1}

:class:`Perturbation` is the validated, frozen form (:func:`load_perturbation` reads a file). What each entry
does, and where it acts:

- ``mu_*_scale`` and ``mass_scale`` change the plant's parameter vector (the Pacejka peak factors ``mu_f``,
  ``mu_r``; ``m`` and ``I_z``): :meth:`Perturbation.vehicle`. Every plant backend takes a vehicle, so these
  act in the in-process plant, the C loop and the plant FMU alike.
- ``delay_s`` and ``lag_s`` act on the commands ``[a, delta_dot]`` between the controller and the plant
  (:class:`Actuator`, mirrored by ``wmpc_loop.c``): command -> pure delay -> first-order lag -> plant. A delay
  that is not a whole number of 0.02 s steps applies, during each step, the step's mean of the delayed held
  command (the two neighbouring held commands weighted by the fraction). The lag is the exact discretisation
  of ``tau dy/dt = u - y`` for a held input, ``y += (1 - exp(-dt/tau)) (u - y)``, and the plant gets the lag's
  output after the step's update. The acceleration fed back as the NMPC's state ``a`` is the applied one.
- ``noise`` is added to what the controller measures (not to the plant): Gaussian with the given standard
  deviations on x and y (``pos_m`` each), yaw, v_lon and v_lat (``vel_mps`` each) and yaw rate; none on the
  steering angle and the acceleration. The sequence is drawn in Python only (:class:`NoiseStream`, numpy's
  seeded generator) and handed to the C loop as an array, so both loops see the same numbers.

:class:`PerturbedPlant` puts the three together in front of any plant: ``ClosedLoop`` drives it in the C loop
when its inner plant is the compiled :class:`~wmpc_fmi.sim.plant.CasadiPlant`, else in the Python loop.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..vehicle import SIM_DT, VehicleParams

#: longest delay the loops buffer, in steps (C: WMPC_DELAY_CAP); a delay uses n + 2 of them
DELAY_CAP = 128
#: the longest delay a file may ask for [s]
MAX_DELAY_S = (DELAY_CAP - 3) * SIM_DT
#: the longest lag time constant [s]
MAX_LAG_S = 10.0
#: command channels, in the order of the plant input
CHANNELS = ("accel", "steer")
#: noise fields and the NMPC state components each one acts on (x, y, psi, v_lon, v_lat, r, delta, a)
NOISE_COLUMNS = {"pos_m": (0, 1), "yaw_rad": (2,), "vel_mps": (3, 4), "yaw_rate_rps": (5,)}
#: the plant FMU's perturbation parameters (fmus/variables.yaml ``perturbation``), in value-reference order
FMU_PERTURB_KEYS = ("delay_accel", "delay_steer", "lag_accel", "lag_steer", "noise_pos", "noise_yaw", "noise_vel",
                    "noise_yaw_rate", "noise_seed", "a0")
#: the keys a file may have
KEYS = ("mu_scale", "mu_f_scale", "mu_r_scale", "mass_scale", "delay_s", "lag_s", "noise")


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the measurement noise and the seed of its sequence (see the module docstring)."""

    pos_m: float = 0.0
    yaw_rad: float = 0.0
    vel_mps: float = 0.0
    yaw_rate_rps: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        return any(getattr(self, k) > 0 for k in NOISE_COLUMNS)

    def sigma(self) -> np.ndarray:
        """``(8,)`` standard deviation per NMPC state component."""
        s = np.zeros(8)
        for key, cols in NOISE_COLUMNS.items():
            s[list(cols)] = getattr(self, key)
        return s


@dataclass(frozen=True)
class Perturbation:
    """How the plant differs from the controller's model (:func:`load_perturbation`, :meth:`from_dict`).

    Attributes:
        mu_f_scale, mu_r_scale: factors on the front and rear tyres' friction (Pacejka peak factor), > 0.
        mass_scale: factor on mass and yaw inertia, > 0.
        delay_s: pure delay ``(accel, steer)`` of the commands [s], 0..:data:`MAX_DELAY_S`.
        lag_s: first-order lag time constants ``(accel, steer)`` [s], 0..:data:`MAX_LAG_S` (0: none).
        noise: measurement noise.
        source: where it was read from (for messages; not part of its identity).

    Raises:
        ConfigError: a value out of range or not finite (every problem, each with its field).
    """

    mu_f_scale: float = 1.0
    mu_r_scale: float = 1.0
    mass_scale: float = 1.0
    delay_s: tuple[float, float] = (0.0, 0.0)
    lag_s: tuple[float, float] = (0.0, 0.0)
    noise: SensorNoise = field(default_factory=SensorNoise)
    source: str = field(default="", compare=False)

    def __post_init__(self):
        problems = []

        def num(name, v, lo, hi, lo_open=False):
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and (v > lo if lo_open else v >= lo) and v <= hi
            if not ok:
                rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
                problems.append(f"{name}={v!r} (valid: a finite number in {rng})")

        for name in ("mu_f_scale", "mu_r_scale", "mass_scale"):
            num(name, getattr(self, name), 0.0, 10.0, lo_open=True)
        for name, hi in (("delay_s", MAX_DELAY_S), ("lag_s", MAX_LAG_S)):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and len(v) == 2):
                problems.append(f"{name}={v!r} (valid: two numbers (accel, steer))")
                continue
            for ch, x in zip(CHANNELS, v):
                num(f"{name}.{ch}", x, 0.0, hi)
        n = self.noise
        if not isinstance(n, SensorNoise):
            problems.append(f"noise={n!r} (valid: a SensorNoise)")
        else:
            for key in NOISE_COLUMNS:
                num(f"noise.{key}", getattr(n, key), 0.0, 100.0)
            if not (isinstance(n.seed, int) and not isinstance(n.seed, bool) and n.seed >= 0):
                problems.append(f"noise.seed={n.seed!r} (valid: an integer >= 0)")
        if problems:
            where = f"{self.source}: " if self.source else ""
            raise ConfigError(f"{where}perturbation: " + "; ".join(problems))

    # -- reading and writing
    @classmethod
    def from_dict(cls, d, source: str = "") -> Perturbation:
        """The perturbation of a mapping in the file format (module docstring); ``source`` names it in errors.

        Raises:
            ConfigError: unknown keys, ``mu_scale`` together with a per-axle factor, values of the wrong type or
                out of range (each problem named with its field).
        """
        where = f"{source}: " if source else ""
        if d is None:
            d = {}
        if not isinstance(d, dict):
            raise ConfigError(f"{where}perturbation: expected a mapping, got {type(d).__name__}")
        unknown = sorted(set(d) - set(KEYS))
        if unknown:
            raise ConfigError(f"{where}perturbation: unknown key(s) {unknown}; valid: {', '.join(KEYS)}")
        kw: dict = {}
        if "mu_scale" in d:
            if "mu_f_scale" in d or "mu_r_scale" in d:
                raise ConfigError(f"{where}perturbation: mu_scale with mu_f_scale/mu_r_scale; give one or the other")
            kw["mu_f_scale"] = kw["mu_r_scale"] = d["mu_scale"]
        for k in ("mu_f_scale", "mu_r_scale", "mass_scale"):
            if k in d:
                kw[k] = d[k]
        for k in ("delay_s", "lag_s"):
            if k in d:
                kw[k] = _per_channel(d[k], k, where)
        if "noise" in d:
            kw["noise"] = _noise(d["noise"], where)
        return cls(**kw, source=source)

    def to_dict(self) -> dict:
        """The canonical mapping (every field, per-axle and per-channel), which :meth:`from_dict` reads back."""
        return {"mu_f_scale": self.mu_f_scale, "mu_r_scale": self.mu_r_scale, "mass_scale": self.mass_scale,
                "delay_s": dict(zip(CHANNELS, self.delay_s)), "lag_s": dict(zip(CHANNELS, self.lag_s)),
                "noise": {k: getattr(self.noise, k) for k in (*NOISE_COLUMNS, "seed")}}

    @property
    def content_hash(self) -> str:
        """sha256 of :meth:`to_dict` (canonical JSON): the same perturbation gives the same hash."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    # -- what it changes
    @property
    def is_nominal(self) -> bool:
        """True when the plant is the model (no factor, delay, lag or noise)."""
        return self == Perturbation()

    @property
    def mu_scale(self) -> float:
        """The smaller axle friction factor (what the g-g limits of the plant scale with)."""
        return min(self.mu_f_scale, self.mu_r_scale)

    @property
    def acts_on_commands(self) -> bool:
        return any(v > 0 for v in self.delay_s + self.lag_s)

    def vehicle(self, p: VehicleParams) -> VehicleParams:
        """``p`` with the friction and mass factors applied (the plant's parameters)."""
        if self.mu_f_scale == self.mu_r_scale == self.mass_scale == 1.0:
            return p
        return p.replace(mu_f=p.tyre.mu_f * self.mu_f_scale, mu_r=p.tyre.mu_r * self.mu_r_scale,
                         m=p.chassis.m * self.mass_scale, I_z=p.chassis.I_z * self.mass_scale)

    def actuator_constants(self, dt: float = SIM_DT):
        """``(steps, frac, alpha)``, each per channel: whole steps and fraction of the delay, and the lag's
        ``1 - exp(-dt/tau)`` (0 where there is no lag). The C loop gets these same numbers."""
        steps, frac, alpha = [], [], []
        for d, tau in zip(self.delay_s, self.lag_s):
            q = d / dt
            n = int(math.floor(q + 1e-9))
            f = q - n
            steps.append(n)
            frac.append(0.0 if f < 1e-9 else f)
            alpha.append(-math.expm1(-dt / tau) if tau > 0 else 0.0)
        return tuple(steps), tuple(frac), tuple(alpha)

    def fmu_parameters(self, a0: float = 0.0) -> dict:
        """``{FMU_PERTURB_KEYS entry: SI value}``: what the plant FMU's perturbation parameters are set to (friction
        and mass go into its vehicle parameters, :meth:`vehicle`); ``a0`` the acceleration the actuators hold."""
        n = self.noise
        return dict(zip(FMU_PERTURB_KEYS, (*self.delay_s, *self.lag_s, n.pos_m, n.yaw_rad, n.vel_mps,
                                           n.yaw_rate_rps, float(n.seed), float(a0))))

    def replace(self, **changes) -> Perturbation:
        """A copy with fields changed; ``mu_scale`` sets both axles, ``delay_s``/``lag_s`` take one number for
        both channels, ``noise_scale`` multiplies every noise deviation."""
        import dataclasses

        kw = dict(changes)
        if "mu_scale" in kw:
            kw["mu_f_scale"] = kw["mu_r_scale"] = kw.pop("mu_scale")
        for k in ("delay_s", "lag_s"):
            if k in kw and not isinstance(kw[k], tuple):
                kw[k] = (float(kw[k]), float(kw[k]))
        if "noise_scale" in kw:
            s = float(kw.pop("noise_scale"))
            n = kw.get("noise", self.noise)
            kw["noise"] = dataclasses.replace(n, **{k: getattr(n, k) * s for k in NOISE_COLUMNS})
        return dataclasses.replace(self, **kw)

    def describe(self) -> str:
        """One line: the entries that differ from the model."""
        parts = []
        if self.mu_f_scale == self.mu_r_scale != 1.0:
            parts.append(f"mu x {self.mu_f_scale:g}")
        elif (self.mu_f_scale, self.mu_r_scale) != (1.0, 1.0):
            parts.append(f"mu_f x {self.mu_f_scale:g}, mu_r x {self.mu_r_scale:g}")
        if self.mass_scale != 1.0:
            parts.append(f"mass x {self.mass_scale:g}")
        for name, v in (("delay", self.delay_s), ("lag", self.lag_s)):
            if v[0] == v[1] != 0:
                parts.append(f"{name} {v[0] * 1e3:g} ms")
            elif v != (0.0, 0.0):
                parts.append(f"{name} accel {v[0] * 1e3:g} ms / steer {v[1] * 1e3:g} ms")
        if self.noise.active:
            n = self.noise
            parts.append(f"noise ({n.pos_m:g} m, {n.yaw_rad:g} rad, {n.vel_mps:g} m/s, {n.yaw_rate_rps:g} rad/s, "
                         f"seed {n.seed})")
        return ", ".join(parts) or "nominal"


def _per_channel(v, key: str, where: str) -> tuple:
    if isinstance(v, dict):
        unknown = sorted(set(v) - set(CHANNELS))
        if unknown:
            raise ConfigError(f"{where}perturbation: {key}: unknown channel(s) {unknown}; valid: {', '.join(CHANNELS)}")
        return tuple(v.get(ch, 0.0) for ch in CHANNELS)
    return (v, v)


def _noise(v, where: str) -> SensorNoise:
    if not isinstance(v, dict):
        raise ConfigError(f"{where}perturbation: noise={v!r} (valid: a mapping with {', '.join(NOISE_COLUMNS)}, seed)")
    unknown = sorted(set(v) - set(NOISE_COLUMNS) - {"seed"})
    if unknown:
        raise ConfigError(f"{where}perturbation: noise: unknown key(s) {unknown}; valid: "
                          f"{', '.join((*NOISE_COLUMNS, 'seed'))}")
    return SensorNoise(**v)


def load_perturbation(path) -> Perturbation:
    """Read a perturbation file (YAML or JSON; the format of the module docstring).

    Raises:
        ConfigError: the file cannot be read or parsed, or a field is invalid (the message names file and field).
    """
    import yaml

    p = Path(path)
    try:
        raw = yaml.safe_load(p.read_text())
    except OSError as e:
        raise ConfigError(f"--perturb {p}: cannot read it ({e.strerror or e})") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not YAML/JSON ({e})") from None
    return Perturbation.from_dict(raw, source=str(p))


def as_perturbation(value) -> Perturbation | None:
    """``None``, a :class:`Perturbation`, a mapping or a file path, as a perturbation (``None`` stays ``None``)."""
    if value is None or isinstance(value, Perturbation):
        return value
    if isinstance(value, dict):
        return Perturbation.from_dict(value)
    return load_perturbation(value)


class Actuator:
    """Delay and lag of the commands (the Python side; ``wmpc_loop.c`` ``actuate`` is the same operations).

    A ring of the last :data:`DELAY_CAP` commands; :meth:`apply` pushes a command and returns the one the plant
    gets now. Its state is the ring, the ring's head and the lag outputs (plain arrays: copyable).
    """

    def __init__(self, p: Perturbation, dt: float = SIM_DT):
        self.steps, self.frac, self.alpha = p.actuator_constants(dt)
        self.buf = np.zeros((DELAY_CAP, 2))
        self.head = 0
        self.y = np.zeros(2)

    def reset(self, a0: float) -> None:
        """Before the first command: the actuators hold acceleration ``a0`` and steering rate 0."""
        self.buf[:, 0] = a0
        self.buf[:, 1] = 0.0
        self.head = 0
        self.y[:] = (a0, 0.0)

    def apply(self, cmd) -> np.ndarray:
        """Push command ``(2,)`` [a, delta_dot]; the applied ``(2,)``."""
        self.buf[self.head] = cmd
        self.head = (self.head + 1) % DELAY_CAP
        out = np.empty(2)
        for j in range(2):
            n, f = self.steps[j], self.frac[j]
            if n == 0 and f == 0.0:
                u = float(cmd[j])
            else:
                u = float(self.buf[(self.head - 1 - n) % DELAY_CAP, j])
                if f > 0.0:
                    u = (1.0 - f) * u + f * float(self.buf[(self.head - 2 - n) % DELAY_CAP, j])
            if self.alpha[j] > 0.0:
                self.y[j] = self.y[j] + self.alpha[j] * (u - self.y[j])
                u = float(self.y[j])
            out[j] = u
        return out


class NoiseStream:
    """The measurement noise sequence: numpy's seeded generator, reseeded at :meth:`reset`, drawn in blocks.

    Both loops take :meth:`draw` ``(n, 8)`` at the start of a run of ``n`` steps (row ``k`` goes with step ``k``),
    so the Python and the C loop see the same numbers for the same file.
    """

    def __init__(self, noise: SensorNoise):
        self.noise = noise
        self._sigma = noise.sigma()
        self._cols = [j for j in range(8) if self._sigma[j] > 0]
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.noise.seed)

    def draw(self, n: int) -> np.ndarray:
        """``(n, 8)`` noise [SI] (zeros in the columns without noise)."""
        out = np.zeros((int(n), 8))
        if self._cols:
            z = self.rng.standard_normal((int(n), len(self._cols)))
            out[:, self._cols] = z * self._sigma[self._cols]
        return out


class PerturbedPlant:
    """A plant behind actuators with delay and lag, measured with noise, its friction and mass scaled.

    Offers the :class:`~wmpc_fmi.sim.plant.Plant` interface: :meth:`step` takes the controller's command and
    gives the plant state (true, without noise); the loop reads :attr:`applied` (the command the plant got) and
    adds :attr:`noise` to what the controller measures.

    Where the inner plant applies the perturbation itself (the plant FMU with its perturbation parameters,
    :class:`~wmpc_fmi.sim.fmu_plant.FmuPlant` ``perturbation=``), :attr:`in_plant` is true: the actuators are the
    plant's, :attr:`applied` is what it reports, :attr:`noise` is ``None`` and the loop reads the measured state
    from :meth:`seen` (the plant's own seeded noise, docs/fmu.md) instead of adding a drawn one.

    Args:
        perturbation: the :class:`Perturbation` (or a mapping or file path).
        inner: the plant to perturb, built with :meth:`Perturbation.vehicle` of its vehicle by
            :func:`perturbed_plant`; pass your own only if you applied the factors yourself.
    """

    def __init__(self, perturbation, inner):
        self.perturbation = as_perturbation(perturbation) or Perturbation()
        self.inner = inner
        self.dt = inner.dt
        self.in_plant = getattr(inner, "perturbation", None) == self.perturbation
        self.actuator = None if self.in_plant else Actuator(self.perturbation, self.dt)
        self.noise = (NoiseStream(self.perturbation.noise) if self.perturbation.noise.active and not self.in_plant
                      else None)
        #: the loop takes the measured state from the plant (:meth:`seen`)
        self.measures = self.in_plant and self.perturbation.noise.active
        self.applied = np.zeros(2)

    @property
    def vehicle(self):
        return getattr(self.inner, "vehicle", None)

    @property
    def x(self):
        return self.inner.x

    @x.setter
    def x(self, value):
        self.inner.x = value

    @property
    def derived(self):
        return getattr(self.inner, "derived", None)

    def reset(self, x0, a0: float = 0.0) -> None:
        if self.in_plant:
            self.inner.reset(x0, a0=a0)
            self.applied = np.asarray(self.inner.applied, float).copy()
            return
        self.inner.reset(x0)
        self.actuator.reset(a0)
        self.applied = np.array([a0, 0.0])
        if self.noise is not None:
            self.noise.reset()

    def step(self, u) -> np.ndarray:
        if self.in_plant:
            x = self.inner.step(u)
            self.applied = np.asarray(self.inner.applied, float).copy()
            return x
        self.applied = self.actuator.apply(u)
        return self.inner.step(self.applied)

    def seen(self, a: float) -> np.ndarray:
        """``(8,)`` the plant's measured state (its own noise) and acceleration ``a``; only where :attr:`measures`."""
        out = np.empty(8)
        out[:7] = self.inner.measured
        out[7] = a
        return out

    def close(self) -> None:
        self.inner.close()


def perturbed_plant(perturbation, name: str = "casadi", vehicle: VehicleParams | None = None,
                    in_fmu: bool | None = None, **kwargs):
    """The plant backend ``name`` (:func:`~wmpc_fmi.sim.plant.make_plant`) with ``perturbation`` applied: its
    vehicle scaled and, where the perturbation acts on commands or measurements, behind a :class:`PerturbedPlant`
    (``None`` or a nominal perturbation: the plain backend).

    For ``name="fmu"`` the delay, lag and noise go into the FMU's own perturbation parameters where it has them (the
    project's plant FMU, no ``mapping``; ``in_fmu=None``, the default, or ``True``, which raises ConfigError where it
    cannot); ``in_fmu=False`` keeps them in Python in front of the FMU, as for any other plant."""
    from ..vehicle import load_vehicle_params
    from .plant import make_plant

    p = as_perturbation(perturbation)
    if p is None or p.is_nominal:
        return make_plant(name, **({"vehicle": vehicle} if vehicle is not None else {}), **kwargs)
    base = vehicle or load_vehicle_params()
    if name == "fmu" and in_fmu is not False and (p.acts_on_commands or p.noise.active):
        inner = make_plant(name, vehicle=p.vehicle(base), **kwargs)
        if inner.supports_perturbation:
            inner.perturbation = p
            return PerturbedPlant(p, inner)
        if in_fmu:
            inner.close()
            raise ConfigError(f"{inner.fmu_path.name}: has no perturbation parameters (delay_accel, ..., noise_seed); "
                              "only the project's plant FMU without a mapping has them")
        return PerturbedPlant(p, inner)
    return PerturbedPlant(p, make_plant(name, vehicle=p.vehicle(base), **kwargs))
