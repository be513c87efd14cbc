"""Whether a set of artefacts belongs together: ``wmpc verify`` (and ``wmpc pipeline verify``).

The artefacts record what made them (hashes, the evaluation version of :mod:`wmpc_fmi.sim.version`); this
module checks those records against each other and against today's code, in the order the artefacts were
made, and stops at the first mismatch:

1. ``catalog``: the file loads and its stored content hash matches its sets (:meth:`Catalog.load`).
2. ``catalog evaluation version``: the version the catalog's run recorded equals today's for the run's
   evaluation settings (no laps driven; skipped for a catalog made before versions were recorded).
3. ``certification evaluation version``: the same for the catalog's last certification.
3b. ``certification envelope``: the envelope stored in the certification record (``wmpc catalog envelope -o``)
   was measured on this catalog: the hash of every set it names equals that set's hash here, the catalog's
   content hash too where a policy (which switches over all sets) was driven, its method's version
   (``rl.envelope.ENVELOPE_VERSION``) and its laps' evaluation version are today's. Skipped where there is no
   envelope or it was recorded before these fields were (``require_envelope``: then it fails).
4. ``catalog run``: where the run folder is at hand (``root / provenance.run``), its trial file has the
   sha256 the catalog recorded and holds every catalog set as one of its trials (same θ).
5. ``catalog run rechecks`` (``recheck > 0``): that many of the run's θ evaluated again under today's
   evaluation give the recorded J (:func:`wmpc_fmi.mobo.recheck.recheck`).
6. ``policy <file>``: each policy (``.onnx``, rule ``.json``, fitted Q ``.pt``, PPO ``.zip``) indexes this
   catalog (its stored catalog hash, else its action count).
7. ``package <dir>``: each exported controller package's manifest carries this catalog's hash, and, where
   it records them, the vehicle in use and its set's policy (one of the policies given).
8. ``fmu <file>``: each FMU carries a provenance record (``extra/org.wmpc-fmi/provenance.json``,
   :mod:`wmpc_fmi.export.provenance`) whose catalog hash is this catalog's, whose policy sha256 is one of the
   policies given, and whose vehicle digest is the vehicle in use's (``$WMPC_VEHICLE``, else the packaged one;
   ``wmpc pipeline verify`` uses the pipeline's ``vehicle:``).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import WmpcError

logger = logging.getLogger(__name__)


class VerifyError(WmpcError, ValueError):
    """A set of artefacts does not belong together; ``check`` names the first check that failed."""

    def __init__(self, check: str, message: str):
        super().__init__(f"{check}: {message}")
        self.check = check


@dataclass(frozen=True)
class Check:
    """One check's outcome: ``ok`` True (passed), False (failed) or None (skipped, ``detail`` says why)."""

    name: str
    ok: bool | None
    detail: str


def _fail(checks: list, name: str, detail: str):
    checks.append(Check(name, False, detail))
    raise VerifyError(name, detail)


def _run_config(catalog):
    from ..mobo.config import config_from_dict

    raw = catalog.provenance.get("config")
    if not isinstance(raw, dict):
        return None
    # the run's config as it ran (smoke overrides already merged in; "smoke_test" says whether they were)
    raw = {k: v for k, v in raw.items() if k != "smoke_test"}
    return config_from_dict(raw, where="catalog provenance.config", smoke=False)


def _check_versions(catalog, checks: list) -> None:
    from ..mobo.evaluate import settings_version
    from ..sim.version import compare_versions, evaluation_version

    prov = catalog.provenance
    recorded = prov.get("evaluation_version")
    if not recorded:
        checks.append(Check("catalog evaluation version", None,
                            "not recorded (a catalog made before evaluation versions; --recheck N evaluates its "
                            "run again)"))
    else:
        cfg = _run_config(catalog)
        if cfg is None:
            _fail(checks, "catalog evaluation version", "recorded, but the catalog holds no run config to compare")
        diff = compare_versions(recorded, settings_version(cfg.evaluation, cfg.track_options))
        if diff:
            _fail(checks, "catalog evaluation version", f"the run was scored under {recorded.get('id')}, today's "
                  "evaluation differs: " + "; ".join(diff))
        checks.append(Check("catalog evaluation version", True, f"{recorded['id']} (today's)"))
    cert = prov.get("certification") or {}
    if not cert.get("evaluation_version"):
        checks.append(Check("certification evaluation version", None,
                            "not recorded" if cert else "the catalog is not certified"))
        return
    now = evaluation_version(cert.get("profile"), cert.get("tracks", ()), track_options=cert.get("track_options"))
    diff = compare_versions(cert["evaluation_version"], now)
    if diff:
        _fail(checks, "certification evaluation version", "certified under "
              f"{cert['evaluation_version'].get('id')}, today's evaluation differs: " + "; ".join(diff))
    checks.append(Check("certification evaluation version", True, f"{now['id']} (today's)"))


def _check_envelope(catalog, checks: list, require: bool = False) -> None:
    from ..mpc.catalog import set_hash
    from ..rl.envelope import ENVELOPE_VERSION
    from ..sim.version import compare_versions, evaluation_version

    name = "certification envelope"
    cert = catalog.provenance.get("certification") or {}
    env = cert.get("envelope")
    if not isinstance(env, dict) or not env:
        why = "the certification record has no envelope" if cert else "the catalog is not certified"
        if require:
            _fail(checks, name, why + " (wmpc catalog envelope ... -o CATALOG stores one)")
        checks.append(Check(name, None, why))
        return
    if not isinstance(env.get("set_hashes"), dict) or not isinstance(env.get("evaluation_version"), dict):
        why = "recorded without its set hashes and evaluation version (an envelope made before they were recorded)"
        if require:
            _fail(checks, name, why + ": measure it again")
        checks.append(Check(name, None, why))
        return
    opts = env.get("options") or {}
    sets = list(opts.get("sets") or [])
    for k in sets:
        if not (isinstance(k, int) and 0 <= k < len(catalog)):
            _fail(checks, name, f"names set {k!r}, the catalog has sets 0..{len(catalog) - 1}")
        want, have = env["set_hashes"].get(str(k)), set_hash(catalog.theta[k])
        if want != have:
            _fail(checks, name, f"set {k} was measured with θ hash {str(want)[:12]}…, the catalog's set {k} has "
                  f"{have[:12]}…")
    if opts.get("policy") and env.get("catalog_hash") != catalog.content_hash:
        _fail(checks, name, f"measured with a policy over catalog {str(env.get('catalog_hash'))[:12]}…, this "
              f"catalog is {catalog.content_hash[:12]}…")
    if env.get("envelope_version") != ENVELOPE_VERSION:
        _fail(checks, name, f"envelope version {env.get('envelope_version')!r}, today's is {ENVELOPE_VERSION}")
    ev = env["evaluation_version"]
    usage = opts.get("usage", 0.85)
    now = evaluation_version(ev.get("profile"), tuple(ev.get("tracks") or ()),
                             track_options={"usage_lat": usage, "usage_lon": usage})
    diff = compare_versions(ev, now)
    if diff:
        _fail(checks, name, "measured under another evaluation than today's: " + "; ".join(diff))
    checks.append(Check(name, True, f"sets {sets}{' and the policy' if opts.get('policy') else ''} as measured, "
                        f"evaluation on {', '.join(ev.get('tracks') or ())} today's, envelope version "
                        f"{ENVELOPE_VERSION}"))


def _check_run(catalog, root: Path, recheck_n: int, checks: list) -> None:
    from ..common.files import file_sha256
    from ..mobo.run import TRIALS, load_trials

    prov = catalog.provenance
    run = prov.get("run")
    if not run:
        checks.append(Check("catalog run", None, "the catalog names no MOBO run"))
        return
    run_dir = Path(run) if Path(run).is_absolute() else root / run
    trials_file = run_dir / prov.get("trials_file", TRIALS)
    if not trials_file.is_file():
        checks.append(Check("catalog run", None, f"{trials_file} not here (pass --root where the run folder is)"))
        return
    want = prov.get("trials_sha256")
    if want and file_sha256(trials_file) != want:
        _fail(checks, "catalog run", f"{trials_file} has sha256 {file_sha256(trials_file)[:12]}…, the catalog "
              f"was reduced from {want[:12]}… (the trial file changed since)")
    trials = {t["trial"]: t for t in load_trials(run_dir)}
    for i, obj in enumerate(catalog.objectives):
        t = trials.get((obj or {}).get("trial"))
        if t is None or not np.allclose(np.asarray(t["theta"], float), catalog.theta[i], rtol=1e-9, atol=1e-12):
            _fail(checks, "catalog run", f"set {i} (trial {(obj or {}).get('trial')}) is not a trial of {trials_file}")
    checks.append(Check("catalog run", True, f"{trials_file}: sha256 as recorded, all {len(catalog)} sets are its trials"))
    if recheck_n <= 0:
        return
    from ..mobo.recheck import recheck

    cfg = _run_config(catalog)
    if cfg is None:
        _fail(checks, "catalog run rechecks", "the catalog holds no run config to evaluate with")
    res = recheck(run_dir, cfg, n=recheck_n)
    drift = ", ".join(f"{g} J0 {d['J0']:+.1%} J1 {d['J1']:+.1%}" for g, d in res["drift"].items())
    if not res["consistent"]:
        _fail(checks, "catalog run rechecks", f"{res['n']} θ of {run_dir} evaluated again differ from the "
              f"recorded J (median {drift}; labels changed {res['labels_changed']}): the catalog was scored "
              "under another evaluation")
    checks.append(Check("catalog run rechecks", True, f"{res['n']} θ evaluated again: {drift}"))


def _check_policy(path: Path, catalog, checks: list) -> None:
    from ..rl.observation import PolicyError
    from ..rl.policy import load_policy

    name = f"policy {path}"
    try:
        pol = load_policy(path, catalog)
        if path.suffix == ".pt":
            import torch

            stored = (torch.load(path, map_location="cpu", weights_only=True).get("meta") or {}).get("catalog_hash")
            if stored and stored != catalog.content_hash:
                raise PolicyError(f"{path}: fitted on catalog {stored[:12]}…, given {catalog.content_hash[:12]}…")
    except PolicyError as exc:
        _fail(checks, name, str(exc))
    stored = getattr(pol, "catalog_hash", None) or getattr(pol, "metadata", {}).get("wmpc.catalog_hash")
    checks.append(Check(name, True, f"{pol.n_actions} actions" + (", catalog hash as recorded" if stored else
                                                                  " (no catalog hash stored: action count only)")))
    pol.close()


def _check_provenance(name: str, where, rec: dict, catalog, policy_hashes: dict, checks: list) -> str:
    """The hashes of an artefact's provenance record against the catalog, the policies and the vehicle in use
    (the first that differs fails); what was compared, for the check's detail."""
    from ..sim.version import vehicle_digest

    done = []
    if rec.get("catalog_hash") is not None:
        if rec["catalog_hash"] != catalog.content_hash:
            _fail(checks, name, f"{where}: catalog_hash {str(rec['catalog_hash'])[:12]}…, the catalog is "
                  f"{catalog.content_hash[:12]}…")
        done.append("catalog")
    pol = rec.get("policy_sha256")
    if pol is not None and policy_hashes:
        if pol not in policy_hashes.values():
            given = ", ".join(f"{Path(p).name} {h[:12]}…" for p, h in policy_hashes.items())
            _fail(checks, name, f"{where}: policy_sha256 {pol[:12]}…, not one of the policies given ({given})")
        done.append("policy")
    veh = (rec.get("vehicle") or {}).get("digest")
    if veh is not None:
        now = vehicle_digest()
        if veh != now:
            _fail(checks, name, f"{where}: vehicle digest {veh[:12]}… ({(rec.get('vehicle') or {}).get('name')}), the "
                  f"vehicle in use is {now[:12]}… (set $WMPC_VEHICLE to the vehicle file it was exported for)")
        done.append("vehicle")
    return ", ".join(done)


def _check_package(path: Path, catalog, policy_hashes: dict, checks: list) -> None:
    from ..export.controller import MANIFEST

    name = f"package {path}"
    man = path / MANIFEST if path.is_dir() else path
    if not man.is_file():
        _fail(checks, name, f"no {MANIFEST} in {path}")
    try:
        d = json.loads(man.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        _fail(checks, name, f"{man}: not a JSON manifest ({exc})")
    if not isinstance(d, dict):
        _fail(checks, name, f"{man}: not a JSON manifest (a {type(d).__name__})")
    if d.get("catalog_hash") != catalog.content_hash:
        _fail(checks, name, f"{man}: catalog_hash {str(d.get('catalog_hash'))[:12]}…, the catalog is "
              f"{catalog.content_hash[:12]}…")
    prov = d.get("provenance") or {}
    rec = {**prov, "vehicle": d.get("vehicle") or prov.get("vehicle")}
    done = _check_provenance(name, man, rec, catalog, policy_hashes, checks)
    checks.append(Check(name, True, f"manifest carries the hashes of this {done or 'catalog'}"))


def _check_fmu(path: Path, catalog, policy_hashes: dict, checks: list) -> None:
    from ..errors import FmuError
    from ..export.provenance import FMU_RECORD, read_fmu_provenance

    name = f"fmu {path}"
    try:
        rec = read_fmu_provenance(path)
    except FmuError as exc:
        _fail(checks, name, str(exc))
    if rec is None:
        _fail(checks, name, f"{path}: carries no provenance record ({FMU_RECORD}): not exported with these hashes")
    done = _check_provenance(name, path, rec, catalog, policy_hashes, checks)
    skipped = "" if "policy" in done or rec.get("policy_sha256") is None else " (policy not checked: none given)"
    checks.append(Check(name, True, f"carries the hashes of this {done or 'nothing'}{skipped}"))


def pipeline_artefacts(root: Path, stages: dict) -> dict:
    """What ``wmpc pipeline verify`` checks, from a pipeline folder's lock (``stages``): ``catalog`` (the
    certified one), ``policies`` (the ONNX and the rule), ``packages`` (the controller packages), ``fmus`` and
    ``absent`` (packages and FMUs the lock records that are not in the folder).

    Raises:
        KeyError: a stage output that is not recorded (the pipeline has not run).
    """
    root = Path(root)
    exported = stages["export"]["outputs"]
    packages = [(root / o["path"]).parent for n, o in exported.items() if n.endswith("_manifest")]
    fmus = [root / o["path"] for n, o in exported.items() if n.startswith("fmu_")]
    return {"catalog": root / stages["certify"]["outputs"]["catalog"]["path"],
            "policies": [root / exported["onnx"]["path"], root / stages["rule"]["outputs"]["rule"]["path"]],
            "packages": [p for p in packages if (p / "manifest.json").is_file()],
            "fmus": [p for p in fmus if p.is_file()],
            # recorded in the lock but not in the folder (a committed subset of a run): named, not checked
            "absent": [p for p in packages if not (p / "manifest.json").is_file()] + [p for p in fmus if not p.is_file()]}


def verify(catalog_path, *, policies=(), packages=(), fmus=(), root=".", recheck: int = 0,
           require_envelope: bool = False) -> list[Check]:
    """Run the checks of the module docstring in order.

    Args:
        catalog_path: the catalog file.
        policies: policy files that must index it.
        packages: exported controller package folders (or their ``manifest.json``).
        fmus: exported FMU files (their provenance records).
        root: the folder the catalog's provenance paths are relative to (where the run folder is).
        recheck: θ of the catalog's run to evaluate again (0: no laps).
        require_envelope: fail where the certification record holds no checkable envelope (else skipped).

    Returns:
        The checks, every one passed or skipped.

    Raises:
        VerifyError: the first check that failed (``.check`` names it); the checks before it are logged.
    """
    from ..mpc.catalog import Catalog

    checks: list[Check] = []
    try:
        try:
            cat = Catalog.load(catalog_path)
        except (WmpcError, OSError, ValueError) as exc:
            _fail(checks, "catalog", str(exc))
        checks.append(Check("catalog", True, f"{catalog_path}: {len(cat)} sets, content hash {cat.content_hash[:12]}…"))
        _check_versions(cat, checks)
        _check_envelope(cat, checks, require_envelope)
        _check_run(cat, Path(root), int(recheck), checks)
        for p in policies:
            _check_policy(Path(p), cat, checks)
        from ..common.files import file_sha256

        hashes = {str(p): file_sha256(p) for p in policies}
        for p in packages:
            _check_package(Path(p), cat, hashes, checks)
        for p in fmus:
            _check_fmu(Path(p), cat, hashes, checks)
    except VerifyError as exc:
        exc.checks = checks
        raise
    return checks
