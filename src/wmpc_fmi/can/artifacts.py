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

