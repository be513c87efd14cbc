# The SIL fixtures of wmpc_fmi.can.pytest_plugin. A project enables them with
# `pytest_plugins = ["wmpc_fmi.can.pytest_plugin"]` in its top-level conftest.py; pytest refuses that line in a
# nested conftest like this one, so the fixtures are imported instead (the --sil-* options then keep their defaults).
from wmpc_fmi.can.pytest_plugin import sil, sil_catalog, sil_fmu, sil_package  # noqa: F401
