"""The CAN bus as an FMU: an FMI 3.0 co-simulation bus-simulation FMU (FMI-LS-BUS ``isBusSimulationFMU="true"``)
with one CAN terminal per node, for FMI tools that connect node FMUs but do not route a bus themselves (an SSP,
a container FMU of fmu-manipulation-toolbox).

:func:`build_bus_fmu` makes ``WmpcCanBus.fmu``: the shared FMI 3.0 glue (``fmus/fmi3``), the LS-BUS wire format
and terminal (``fmus/lsbus``: one ``lsbus_terminal`` per port, the same walk, Format Error answer and queues as
every node FMU) and ``fmus/bus/src/App.c`` (the routing: every frame to every other port, arbitrated by CAN ID
within an event, a confirm to the sender; what the master :mod:`wmpc_fmi.can.vecu` does on its own bus). Port
``p`` is the terminal ``<name>`` with ``<name>.Rx_Data``/``Rx_Clock`` (what the node sent: the node's
``CAN.Tx_Data``/``Tx_Clock`` connect here) and ``<name>.Tx_Data``/``Tx_Clock`` (what it receives: to the
node's ``CAN.Rx_Data``/``Rx_Clock``), value references ``1 + 4p`` .. ``4 + 4p``. No fault injection: the faults
of the SIL stay the master's.
"""

from __future__ import annotations

import hashlib
import logging
import tempfile
import uuid
from pathlib import Path
from string import Template
from xml.sax.saxutils import escape, quoteattr

from ..common.build import compile_shared_library, source_hash
from ..common.resources import resource_dir
from ..errors import ConfigError
from ..vehicle import SIM_DT
from .controller_fmu import UNITS
from .controller_fmu import _variable_xml as variable_xml  # the same rows as the node FMUs'
from .fmi3_node import (
    LS_MANIFEST,
    TERMINALS,
    build_description,
    copy_glue,
    model_description,
    platform_dir,
    units_xml,
    zip_fmu,
)

log = logging.getLogger(__name__)

MODEL_NAME = "WmpcCanBus"
#: the nodes of the loop, in the master's turn order
PORTS = ("Plant", "Policy", "Controller")
MEMBERS = ("Rx_Data", "Rx_Clock", "Tx_Data", "Tx_Clock")
COUNTERS = (("frames_routed", "CAN transmit operations delivered to the ports"),
            ("confirms", "CAN confirm operations sent back to the transmitting ports"),
            ("format_errors", "malformed operations received (answered with a Format Error)"),
            ("frames_dropped", "frames dropped (an Rx queue or a Tx buffer full)"))
FMU_CFLAGS = ("-O2", "-std=c99", "-fPIC", "-ffp-contract=off", "-fvisibility=hidden", "-Wall", "-Wextra",
              "-Werror", "-D_POSIX_C_SOURCE=199309L", "-DFMI3_NODE_CONFIG=\"config.h\"")


def check_ports(ports) -> tuple[str, ...]:
    """The port names: at least two, distinct C identifiers.

    Raises:
        ConfigError: fewer than two, a duplicate or a name that is not an identifier.
    """
    ports = tuple(ports)
    bad = [p for p in ports if not (isinstance(p, str) and p.isidentifier() and p.isascii())]
    if len(ports) < 2 or bad or len(set(ports)) != len(ports):
        raise ConfigError(f"bus FMU: ports={list(ports)!r}: need >= 2 distinct identifiers (bad: {bad})")
    return ports


def bus_variables(ports: tuple[str, ...]) -> list[dict]:
    """Variable rows (as in the nodes' ``variables.yaml``) with value references: four per port, the counters."""
    rows = []
    for p in ports:
        rows += [
            {"key": f"{p}_rx_data", "name": f"{p}.Rx_Data", "type": "Binary", "causality": "input",
             "variability": "discrete", "clocks": f"{p}_rx_clock",
             "description": f"LS-BUS operations node {p} sent (its CAN.Tx_Data)"},
            {"key": f"{p}_rx_clock", "name": f"{p}.Rx_Clock", "type": "Clock", "causality": "input",
             "variability": "discrete", "description": f"ticks when {p}.Rx_Data holds operations (its CAN.Tx_Clock)"},
            {"key": f"{p}_tx_data", "name": f"{p}.Tx_Data", "type": "Binary", "causality": "output",
             "variability": "discrete", "clocks": f"{p}_tx_clock",
             "description": f"LS-BUS operations for node {p}: the other nodes' frames, confirms of its own"},
            {"key": f"{p}_tx_clock", "name": f"{p}.Tx_Clock", "type": "Clock", "causality": "output",
             "variability": "discrete", "description": f"triggered output clock: ticks when {p}.Tx_Data holds operations"},
        ]
    rows += [{"key": k, "name": k, "type": "Int32", "causality": "output", "variability": "discrete",
              "description": d} for k, d in COUNTERS]
    return [{**r, "vr": i} for i, r in enumerate(rows, start=1)]


def terminals_xml(ports: tuple[str, ...]) -> str:
    """``terminalsAndIcons.xml``: one LS-BUS network terminal per port (transceiver matching rule)."""
    terms = []
    for p in ports:
        members = "\n".join(f'      <TerminalMemberVariable variableName="{p}.{m}" memberName="{m}" variableKind="signal"/>'
                            for m in ("Rx_Data", "Tx_Data", "Rx_Clock", "Tx_Clock"))
        terms.append(f'    <Terminal terminalKind="org.fmi-ls-bus.network-terminal" name={quoteattr(p)} '
                     f'matchingRule="org.fmi-ls-bus.transceiver"\n              description="CAN port of node {escape(p)}">\n'
                     f'{members}\n    </Terminal>')
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<!-- One CAN bus terminal per node (FMI-LS-BUS 1.0.0). -->\n'
            '<fmiTerminalsAndIcons fmiVersion="3.0">\n  <Terminals>\n' + "\n".join(terms) + "\n  </Terminals>\n"
            "</fmiTerminalsAndIcons>\n")


def manifest_xml() -> str:
    """The LS-BUS manifest of a bus simulation (version 1.0.0), from the node FMUs' ``fmi-ls-manifest.xml``."""
    text = (resource_dir("fmus") / "lsbus" / "fmi-ls-manifest.xml").read_text()
    text = text.replace('isBusSimulationFMU="false"', 'isBusSimulationFMU="true"')
    text = text.replace("a network FMU (a CAN node), not a bus simulation", "a bus-simulation FMU")
    return text.replace("CAN node with one bus terminal", "CAN bus simulation with one terminal per node")


def build_bus_fmu(out_dir: str | Path, ports=PORTS, *, model_name: str = MODEL_NAME, binary: bool = True) -> Path:
    """Build ``<out_dir>/<model_name>.fmu`` with a CAN terminal per name in ``ports``.

    Raises:
        ConfigError: bad ports or model name. BuildError: the C does not compile.
    """
    ports = check_ports(ports)
    if not (model_name.isidentifier() and model_name.isascii()):
        raise ConfigError(f"bus FMU: model_name={model_name!r} must be a C identifier")
    fm = resource_dir("fmus")
    variables = bus_variables(ports)
    with tempfile.TemporaryDirectory(prefix="wmpc_bus_fmu_") as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        glue = copy_glue(src, frames=False)
        for f in ("lsbus_terminal.c", "lsbus_terminal.h"):
            (src / f).write_bytes((fm / "lsbus" / f).read_bytes())
        (src / "App.c").write_bytes((fm / "bus" / "src" / "App.c").read_bytes())
        digest = source_hash(*sorted(src.iterdir()), extra=",".join(ports))
        token = "{" + str(uuid.UUID(hashlib.md5(digest.encode()).hexdigest())) + "}"
        (src / "config.h").write_text(Template((fm / "bus" / "src" / "config.h.in").read_text()).substitute(
            model_name=model_name, token=token, dt=repr(SIM_DT), n_ports=len(ports),
            port_names=", ".join(f'"{p}"' for p in ports)))
        sources = [*glue, "lsbus_terminal.c", "App.c"]
        (src / "buildDescription.xml").write_text(build_description(
            model_name, sources, note="C99; the LS-BUS glue and the routing in plain C (no library but libm)"))
        by_key = {v["key"]: v for v in variables}
        rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
                'unit="s" description="simulation time"/>']
        rows += [variable_xml(v, {}, by_key) for v in variables]
        outputs = [v for v in variables if v["causality"] == "output"]
        structure = [f'    <Output valueReference="{v["vr"]}"/>' for v in outputs]
        structure += [f'    <InitialUnknown valueReference="{v["vr"]}"/>' for v in outputs if v["type"] != "Binary"]
        (root / "modelDescription.xml").write_text(model_description(
            model_name=model_name, token=token, dt=SIM_DT, variables=rows, structure=structure, units=units_xml({"s": UNITS["s"]}),
            description=f"ideal CAN (classic and FD) bus simulation (FMI-LS-BUS) with a port per node: {', '.join(ports)}"))
        for rel, text in ((TERMINALS, terminals_xml(ports)), (LS_MANIFEST, manifest_xml())):
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_text(text)
        if binary:
            bdir = root / "binaries" / platform_dir()
            bdir.mkdir(parents=True)
            compile_shared_library([src / s for s in sources], bdir / f"{model_name}.so", include_dirs=[src],
                                   cflags=(*FMU_CFLAGS, "-Wno-unused-parameter"), libs=["m"])
        fmu = zip_fmu(root, Path(out_dir) / f"{model_name}.fmu")
    log.info("built %s (ports %s)", fmu, ", ".join(ports))
    return fmu
