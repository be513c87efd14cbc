"""The artefacts a SIL run needs: the plant FMU and a built controller package (made here when not given)."""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)


def prepare(out: str | Path, *, fmu: str | Path | None = None, package: str | Path | None = None,
            catalog: str | Path | None = None) -> tuple[Path, Path]:
    """``(fmu, package)``: the given ones, else the cached project FMU and the controller exported with
    ``catalog`` (default: :func:`wmpc_fmi.rl.switching.default_catalog`, the catalog a shipped policy was trained
    for) into ``out/controller`` and built (reused while its sources are unchanged).

    Raises:
        ConfigError, FmuError, BuildError, ParameterError: the FMU or controller cannot be built.
    """
    from ..export.controller import build_package, export_controller
    from ..export.fmu import cached_fmu

    fmu = Path(fmu) if fmu is not None else cached_fmu()
    if package is None:
        from ..mpc.catalog import Catalog
        from ..rl.switching import default_catalog

        cat = Catalog.load(catalog) if catalog is not None else default_catalog()
        package = export_controller(cat, Path(out) / "controller")
        build_package(package)
        log.info("controller exported with catalog %s (%d sets) to %s", cat.content_hash[:12], len(cat), package)
    return fmu, Path(package)


def prepare_controller_fmu(out: str | Path, package: str | Path) -> Path:
    """The controller vECU FMU of ``package``'s catalog in ``out/controller_fmu`` (built once; rebuilt when the
    catalog, the FMU's C or its variable table change: a stamp of their hashes decides).

    Raises:
        BuildError, ConfigError, ParameterError: the FMU cannot be built.
    """
    from ..common.build import source_hash
    from ..common.resources import resource_dir
    from ..export.controller_fmu import MODEL_NAME, build_controller_fmu
    from ..mpc.catalog import Catalog

    folder = Path(out) / "controller_fmu"
    fmu = folder / f"{MODEL_NAME}.fmu"
    fm = resource_dir("fmus")
    parts = sorted(p for d in ("controller", "lsbus", "fmi3", "can") for p in (fm / d).rglob("*") if p.is_file())
    cat = Path(package) / "catalog.json"
    stamp = source_hash(cat, *parts)
    mark = folder / "stamp.sha256"
    if fmu.is_file() and mark.is_file() and mark.read_text() == stamp:
        return fmu
    build_controller_fmu(Catalog.load(cat), folder)
    mark.write_text(stamp)
    log.info("controller FMU built into %s", fmu)
    return fmu
