"""What an exported artefact was made from: the catalog, policy and vehicle hashes of the set it belongs to.

An FMU carries the record as ``extra/org.wmpc-fmi/provenance.json`` (FMI 2.0 and 3.0 leave ``extra/`` to the
tool that wrote the FMU, in a reverse-domain sub-folder); a controller package carries it as its manifest's
``provenance``. ``wmpc verify --fmu``/``--package`` compare it with the catalog, policies and vehicle it is
verified with (:mod:`wmpc_fmi.pipeline.verify`).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from ..errors import FmuError

#: where an FMU carries its record
FMU_RECORD = "extra/org.wmpc-fmi/provenance.json"
FORMAT = "wmpc-artefact-provenance/1"


def provenance_record(catalog=None, policy: str | Path | None = None, vehicle=None) -> dict:
    """The record of an artefact exported with ``catalog``, the policy file ``policy`` and ``vehicle``.

    Args:
        catalog: the :class:`~wmpc_fmi.mpc.catalog.Catalog` (``None``: none).
        policy: the policy file (its sha256 is recorded; ``None``: none).
        vehicle: :class:`~wmpc_fmi.vehicle.VehicleParams` (default: the vehicle in use).
    """
    from .. import __version__
    from ..common.files import file_sha256
    from ..sim.version import vehicle_digest
    from ..vehicle import load_vehicle_params

    vehicle = vehicle if vehicle is not None else load_vehicle_params()
    return {"format": FORMAT, "wmpc_fmi_version": __version__,
            "catalog_hash": catalog.content_hash if catalog is not None else None,
            "policy_sha256": file_sha256(policy) if policy is not None else None,
            "vehicle": {"name": vehicle.name, "digest": vehicle_digest(vehicle)}}


def stamp_fmu(fmu: str | Path, record: dict) -> Path:
    """Write ``record`` into the FMU at ``fmu`` (in place; a record already there is replaced).

    Raises:
        FmuError: ``fmu`` is not a zip archive.
    """
    fmu = Path(fmu)
    part = fmu.with_name(f".{fmu.name}.part")
    try:
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                if item.filename != FMU_RECORD:
                    zout.writestr(item, zin.read(item.filename))
            info = zipfile.ZipInfo(FMU_RECORD, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zout.writestr(info, json.dumps(record, indent=1, sort_keys=True) + "\n")
    except (OSError, zipfile.BadZipFile) as exc:
        part.unlink(missing_ok=True)
        raise FmuError(f"{fmu}: cannot stamp its provenance: {exc}") from exc
    part.replace(fmu)
    return fmu


def read_fmu_provenance(fmu: str | Path) -> dict | None:
    """The record an FMU carries (``None``: it carries none).

    Raises:
        FmuError: not a zip archive, or a record that is not JSON.
    """
    try:
        with zipfile.ZipFile(fmu) as z:
            if FMU_RECORD not in z.namelist():
                return None
            text = z.read(FMU_RECORD).decode()
    except (OSError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise FmuError(f"{fmu}: not a readable FMU: {exc}") from exc
    try:
        rec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FmuError(f"{fmu}: {FMU_RECORD} is not JSON: {exc}") from exc
    if not isinstance(rec, dict):
        raise FmuError(f"{fmu}: {FMU_RECORD} must be a JSON object, got {type(rec).__name__}")
    return rec
