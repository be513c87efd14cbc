<?xml version="1.0" encoding="UTF-8"?>
<!-- FMI-LS-BUS manifest: a network FMU (a CAN node), not a bus simulation. -->
<fmiLayeredStandardManifest
  xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"
  fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-bus"
  fmi-ls:fmi-ls-version="1.0.0"
  fmi-ls:fmi-ls-description="Layered standard for network communication: CAN node with one bus terminal"
  isBusSimulationFMU="false"/>
