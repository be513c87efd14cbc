"""The catalog A of safe weight sets: the artefact MOBO produces and the RL policy, the exported C
controller and the CAN interface index into.

Files: the project's catalog JSON (``save``/``load``) or a headerless 7-column CSV of θ rows like the
authors' ``paper_catalog_F.csv``. The content hash covers the θ table only (rounded to 1e-9), so the
same sets always give the same hash, whatever the metadata; it is what the CAN weight-set frame and
the exported ``wmpc_catalog.h`` carry.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError
from .assumptions import ControllerAssumptions
from .ocp import THETA_BOUNDS, THETA_EXPERT, THETA_NAMES, theta_problems

FORMAT = "wmpc-catalog/1"
logger = logging.getLogger(__name__)


def theta_table_hash(theta: np.ndarray) -> str:
    """SHA-256 (hex) of the θ table, rows in order, each value printed with 9 decimals."""
    text = "\n".join(",".join(f"{v:.9f}" for v in row) for row in np.asarray(theta, float))
    return hashlib.sha256(text.encode()).hexdigest()


def set_hash(theta_row) -> str:
    """SHA-256 (hex) of one θ set, as :func:`theta_table_hash` of a one-row table: what a certification of
    that set is bound to."""
    return theta_table_hash(np.asarray(theta_row, float).reshape(1, -1))


@dataclass(frozen=True)
class Catalog:
    """A table of weight sets θ ``(n, 7)`` with per-set metadata.

    Attributes:
        theta: ``(n, 7)`` weight sets in :data:`THETA_NAMES` order.
        default: index of the best-trade-off set, the fallback of the controller.
        origin: per set, the segment group it was found for ("curve", "straight", "expert", ...).
        objectives: per set, a dict of objective values (free-form, e.g. J0/J1 per group).
        provenance: where it came from (config, trial file hash, command).
        certified: per set, True/False/None (None: not certified yet, or its certification does not hold:
            see ``certified_hash``).
        certified_hash: per set, the :func:`set_hash` of the θ its certification was made with. ``None`` (in
            code: a catalog certified here) binds each given flag to its set's current θ; a tuple (from a file)
            is checked, and a set whose hash is missing or differs loads as not certified, the reason in
            :attr:`integrity`.
        assumptions: what a controller built from the catalog assumes beyond its model
            (:class:`~wmpc_fmi.mpc.assumptions.ControllerAssumptions`; the file's additive ``assumptions``).
    """

    theta: np.ndarray
    default: int = 0
    origin: tuple = ()
    objectives: tuple = ()
    provenance: dict = field(default_factory=dict)
    certified: tuple = ()
    source: str = ""
    certified_hash: tuple | None = None
    #: what a controller built from the catalog assumes beyond its model (the file's ``assumptions``, an additive
    #: field; not part of the content hash): the exported package and the controller FMU follow it
    assumptions: ControllerAssumptions = ControllerAssumptions()
    #: why a set's certification from the file does not hold (set by ``__post_init__``)
    integrity: tuple = field(default=(), init=False, compare=False, repr=False)

    def __post_init__(self):
        th = np.asarray(self.theta, dtype=float)
        where = self.source or "catalog"
        if th.ndim != 2 or th.shape[1] != 7:
            raise ParameterError(f"{where}: θ table must have 7 columns {THETA_NAMES}, got shape {th.shape}")
        if len(th) == 0:
            raise ParameterError(f"{where}: catalog has no sets")
        problems = [f"set {i}: {p}" for i, row in enumerate(th) for p in theta_problems(row)]
        if problems:
            raise ParameterError(f"{where}: " + "; ".join(problems[:20]) + (" ..." if len(problems) > 20 else ""))
        if (isinstance(self.default, bool) or not isinstance(self.default, (int, np.integer))
                or not 0 <= int(self.default) < len(th)):
            raise ParameterError(f"{where}: default set {self.default!r} must be an integer in [0, {len(th) - 1}]")
        object.__setattr__(self, "default", int(self.default))
        th.setflags(write=False)
        object.__setattr__(self, "theta", th)
        n = len(th)
        for name in ("origin", "objectives", "certified"):
            val = tuple(getattr(self, name))
            if val and len(val) != n:
                raise ParameterError(f"{where}: '{name}' has {len(val)} entries for {n} sets")
            empty = ("",) * n if name == "origin" else (None,) * n
            object.__setattr__(self, name, val or empty)
        now = tuple(set_hash(row) for row in th)
        given = self.certified_hash
        if given is None:  # certified in code: bound to the sets as they are now
            given = tuple(h if c is not None else None for h, c in zip(now, self.certified))
        given = tuple(given)
        if len(given) != n:
            raise ParameterError(f"{where}: 'certified_hash' has {len(given)} entries for {n} sets")
        flags, problems = list(self.certified), []
        for i, (c, h) in enumerate(zip(self.certified, given)):
            if c is None:
                continue
            if not h:
                problems.append(f"set {i}: certified: {c!r} but no certified_hash (not bound to its θ)")
            elif h != now[i]:
                problems.append(f"set {i}: certified: {c!r} for θ {h[:12]}…, the set is now {now[i][:12]}… "
                                "(edited after certification)")
            else:
                continue
            flags[i] = None
        object.__setattr__(self, "certified", tuple(flags))
        object.__setattr__(self, "certified_hash", tuple(now[i] if flags[i] is not None else None
                                                          for i in range(n)))
        object.__setattr__(self, "integrity", tuple(problems))

    def __len__(self) -> int:
        return len(self.theta)

    def __getitem__(self, k: int) -> np.ndarray:
        if not isinstance(k, (int, np.integer)) or not 0 <= int(k) < len(self):
            raise ParameterError(f"catalog set {k!r} out of range: valid 0..{len(self) - 1}")
        return self.theta[int(k)].copy()

    def uncertified(self) -> list[str]:
        """Why this catalog is not certified for deployment: one line per set that is not certified and
        bound to its θ (a failed set, an uncertified one, one edited after certification); ``[]``: every set
        is. What ``wmpc export controller`` and ``wmpc rl export-onnx`` refuse without ``--allow-uncertified``."""
        why = {int(p.split(":")[0].split()[1]): p for p in self.integrity}
        out = []
        for i, c in enumerate(self.certified):
            if c is True:
                continue
            out.append(why.get(i) or f"set {i}: {'failed certification' if c is False else 'never certified'}")
        return out

    @property
    def content_hash(self) -> str:
        return theta_table_hash(self.theta)

    @property
    def hash32(self) -> int:
        """First 32 bits of the content hash (the CAN frame and the C header carry it)."""
        return int(self.content_hash[:8], 16)

    @property
    def track_options(self) -> dict:
        """Speed-profile usage factors (``usage_lat``, ``usage_lon``) the catalog was certified with.

        A catalog is safe under the conditions it was certified in: the shipped one on the built-in tracks
        at 85 % of the g-g-v limits. Laps, RL and SIL with it load computed speed profiles with these
        factors. ``{}`` when the provenance records none (e.g. a CSV catalog).
        """
        prov = self.provenance or {}
        # the latest certification that records usage factors: a re-certification on tracks that carry their
        # own speed (Monteblanco, Modena) records none, and the earlier one's still hold
        certs = [prov.get("certification") or {}] + list(reversed(prov.get("certifications") or []))
        opts = next((c["track_options"] for c in certs if c.get("track_options")), None) or (
            prov.get("config") or {}).get("track_options") or {}
        return {k: float(v) for k, v in opts.items() if k in ("usage_lat", "usage_lon")}

    @property
    def profile(self) -> str | None:
        """Name of the loop profile the catalog was made and certified under (``None``: not recorded, e.g. a
        CSV catalog or one made before profiles existed). Using it under another one logs a warning
        (:func:`wmpc_fmi.mpc.profile.warn_if_other_profile`)."""
        prov = self.provenance or {}
        for where in (prov.get("certification") or {}, prov, (prov.get("config") or {}).get("evaluation") or {}):
            if where.get("profile"):
                return str(where["profile"])
        return None

    def subset(self, keep) -> Catalog:
        """Catalog of the sets in ``keep`` (indices); the default moves with its set or becomes 0."""
        keep = [int(i) for i in keep]
        default = keep.index(self.default) if self.default in keep else 0
        return Catalog(self.theta[keep], default, tuple(self.origin[i] for i in keep),
                       tuple(self.objectives[i] for i in keep), dict(self.provenance),
                       tuple(self.certified[i] for i in keep), self.source,
                       tuple(self.certified_hash[i] for i in keep), self.assumptions)

    # -- files
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "theta_names": list(THETA_NAMES),
            "theta_bounds": THETA_BOUNDS.tolist(),
            "default": int(self.default),
            "content_hash": self.content_hash,
            "sets": [{"theta": [float(v) for v in row], "origin": self.origin[i], "objectives": self.objectives[i],
                      "certified": self.certified[i],
                      **({"certified_hash": self.certified_hash[i]} if self.certified[i] is not None else {})}
                     for i, row in enumerate(self.theta)],
            "provenance": self.provenance,
            **({"assumptions": self.assumptions.to_dict()} if not self.assumptions.is_nominal else {}),
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Catalog:
        """Read a catalog JSON or a headerless 7-column CSV.

        Raises:
            ParameterError: unreadable file, wrong columns, NaN, θ out of bounds, bad default, or a
                JSON whose stored hash does not match its sets.
        """
        path = Path(path)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"{path}: cannot read catalog: {exc}") from exc
        if path.suffix.lower() == ".json":
            try:
                raw = json.loads(text)
            except json.JSONDecodeError as exc:
                raise ParameterError(f"{path}: not valid JSON: {exc}") from exc
            except RecursionError:
                raise ParameterError(f"{path}: nested too deeply to be a catalog") from None
            if not isinstance(raw, dict) or "sets" not in raw:
                raise ParameterError(f"{path}: missing field 'sets' (format {FORMAT})")
            if raw.get("theta_names", list(THETA_NAMES)) != list(THETA_NAMES):
                raise ParameterError(f"{path}: theta_names {raw.get('theta_names')} differ from {list(THETA_NAMES)}")
            sets = raw["sets"]
            problems = _file_problems(raw)
            if problems:
                raise ParameterError(f"{path}: " + "; ".join(problems[:10]) + (" ..." if len(problems) > 10 else ""))
            theta = np.array([s["theta"] for s in sets], dtype=float).reshape(-1, 7)
            cat = cls(theta, raw.get("default", 0), tuple(s.get("origin", "") for s in sets),
                      tuple(s.get("objectives") for s in sets), raw.get("provenance", {}),
                      tuple(s.get("certified") for s in sets), str(path),
                      tuple(s.get("certified_hash") for s in sets), _assumptions(raw, path))
            if cat.integrity:
                logger.warning("%s: %s", path, "; ".join(cat.integrity))
            stored = raw.get("content_hash")
            if stored and stored != cat.content_hash:
                raise ParameterError(f"{path}: content_hash {stored[:12]}… does not match its sets "
                                     f"({cat.content_hash[:12]}…): the file was edited by hand")
            return cat
        rows = []
        for lineno, line in enumerate(text.splitlines(), 1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            cells = line.split(",")
            if len(cells) != 7:
                raise ParameterError(f"{path}:{lineno}: expected 7 columns {THETA_NAMES}, got {len(cells)}")
            try:
                rows.append([float(c) for c in cells])
            except ValueError as exc:
                raise ParameterError(f"{path}:{lineno}: {exc}") from exc
        return cls(np.array(rows, dtype=float).reshape(-1, 7), 0, source=str(path),
                   provenance={"imported_from": str(path)})


def _assumptions(raw: dict, path) -> ControllerAssumptions:
    """The file's ``assumptions`` (absent: none)."""
    a = raw.get("assumptions") or {}
    known = ("model_delay_s", "model_mu_scale", "estimate_friction", "friction_prior", "friction_rise_per_s")
    if not isinstance(a, dict) or set(a) - set(known):
        raise ParameterError(f"{path}: assumptions = {str(a)[:80]}: must be a mapping of {list(known)}")
    try:
        return ControllerAssumptions(**a)
    except (ConfigError, TypeError) as exc:
        raise ParameterError(f"{path}: assumptions: {exc}") from exc


def _file_problems(raw: dict) -> list[str]:
    """Type problems of a catalog JSON's fields (field, value and what is valid), before any is used."""
    out = []
    sets = raw["sets"]
    if not isinstance(sets, list) or not sets:
        return [f"sets = {str(sets)[:60]!r}: must be a non-empty list of {{theta: [7 numbers], ...}}"]
    for i, s in enumerate(sets):
        if not isinstance(s, dict):
            out.append(f"sets[{i}] = {str(s)[:60]!r}: must be a mapping with 'theta'")
            continue
        th = s.get("theta")
        if (not isinstance(th, list) or len(th) != 7
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in th)):
            out.append(f"sets[{i}].theta = {str(th)[:80]}: must be 7 numbers {list(THETA_NAMES)}")
        if s.get("certified") not in (True, False, None):
            out.append(f"sets[{i}].certified = {s['certified']!r}: must be true, false or null")
        if not isinstance(s.get("certified_hash", ""), (str, type(None))):
            out.append(f"sets[{i}].certified_hash = {s['certified_hash']!r}: must be a hex string")
        if not isinstance(s.get("origin", ""), str):
            out.append(f"sets[{i}].origin = {s['origin']!r}: must be a string")
        if not isinstance(s.get("objectives"), (dict, type(None))):
            out.append(f"sets[{i}].objectives = {str(s['objectives'])[:60]}: must be a mapping or null")
    d = raw.get("default", 0)
    if isinstance(d, bool) or not isinstance(d, int):
        out.append(f"default = {d!r}: must be an integer set index 0..{len(sets) - 1}")
    prov = raw.get("provenance", {})
    if not isinstance(prov, dict):
        out.append(f"provenance = {str(prov)[:60]}: must be a mapping")
        prov = {}
    certs = prov.get("certifications", [])
    if not isinstance(certs, list):
        out.append(f"provenance.certifications = {str(certs)[:60]}: must be a list of certification records")
        certs = []
    for where, rec in [("provenance.certification", prov.get("certification", {})),
                       *((f"provenance.certifications[{i}]", c) for i, c in enumerate(certs))]:
        if not isinstance(rec, dict):
            out.append(f"{where} = {str(rec)[:60]}: must be a mapping")
            continue
        topt = rec.get("track_options") or {}
        if not isinstance(topt, dict) or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1 for v in topt.values()):
            out.append(f"{where}.track_options = {str(topt)[:60]}: must map usage_lat/usage_lon to (0, 1]")
        if not isinstance(rec.get("profile", ""), (str, type(None))):
            out.append(f"{where}.profile = {rec['profile']!r}: must be a loop profile name")
    cfg = prov.get("config", {})
    if not isinstance(cfg, dict):
        out.append(f"provenance.config = {str(cfg)[:60]}: must be a mapping")
    if not isinstance(raw.get("content_hash", ""), (str, type(None))):
        out.append(f"content_hash = {raw['content_hash']!r}: must be a hex string")
    return out


def expert_catalog() -> Catalog:
    """A one-set catalog with the hand-tuned expert θ (a fallback where no catalog is given)."""
    return Catalog(THETA_EXPERT[None, :], 0, ("expert",), provenance={"origin": "wmpc_fmi.mpc.ocp.THETA_EXPERT"})
