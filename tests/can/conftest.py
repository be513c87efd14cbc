pytest_plugins = ["wmpc_fmi.can.pytest_plugin"]
