"""The closed loop as an SSP 1.0 package: ``SystemStructure.ssd`` with the FMUs under ``resources/`` and the
start values as a parameter set (``resources/start.ssv``), for FMI 2.0 tools that run SSPs (``fmpy.ssp``).

:func:`write_signal_loop_ssp` wires the FMI 2.0 plant FMU (``wmpc fmu build``) and the signal-level controller
FMU (``build_controller_fmu(..., ControllerFmuOptions(fmi_version=2))``): the plant's states to the state
signals of the controller's inputs, its ``AccelReq``/``SteerRateReq`` to the plant's ``a_req``/``delta_dot``.
SSP has no terminals and SSP 1.0 no Clock connectors, so this is the signal-level loop.

:func:`write_bus_loop_ssp` writes the bus loop of the FMI 3.0 LS-BUS nodes as an SSP 2.0 (each terminal as its
four connections to its port of the bus-simulation FMU) and :func:`check_ssp2` checks one (docs/vecu.md).
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

SSD_NS = 'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" ' \
         'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
SSV_NS = 'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
#: plant output -> controller input (the DBC signal each state goes out as)
PLANT_TO_CONTROLLER = (("x", "PosX"), ("y", "PosY"), ("psi", "Yaw"), ("v_lon", "VLon"), ("v_lat", "VLat"),
                       ("r", "YawRate"), ("delta", "SteerAngle"), ("a_lat", "AccLat"))
CONTROLLER_TO_PLANT = (("AccelReq", "a_req"), ("SteerRateReq", "delta_dot"))
CONTROLLER_OUTPUTS = ("CmdMode", "StepStatus", "ActiveSet", "LatDev", "VelDev", "NodeState", "PathS")


def _connector(name: str, kind: str) -> str:
    return f'          <ssd:Connector name="{name}" kind="{kind}"><ssc:Real/></ssd:Connector>'


def write_signal_loop_ssp(path: str | Path, plant_fmu: str | Path, controller_fmu: str | Path,
                          x0: dict[str, float], *, stop_time: float = 20.0) -> Path:
    """Write ``path`` (``.ssp``).

    Args:
        plant_fmu: the FMI 2.0 plant FMU. controller_fmu: the signal-level controller FMU.
        x0: the plant's initial-state parameters (``x0``, ``y0``, ``psi0``, ``v0``, ...) -> value [SI].
        stop_time: the DefaultExperiment's stop time [s].

    Returns:
        ``path``.
    """
    path = Path(path)
    plant_conn = [_connector(p, "output") for p, _ in PLANT_TO_CONTROLLER] + \
        [_connector(p, "input") for _, p in CONTROLLER_TO_PLANT]
    ctrl_conn = [_connector(c, "input") for _, c in PLANT_TO_CONTROLLER] + \
        [_connector(c, "output") for c, _ in CONTROLLER_TO_PLANT] + [_connector(c, "output") for c in CONTROLLER_OUTPUTS]
    conns = [f'      <ssd:Connection startElement="plant" startConnector="{p}" endElement="controller" '
             f'endConnector="{c}"/>' for p, c in PLANT_TO_CONTROLLER]
    conns += [f'      <ssd:Connection startElement="controller" startConnector="{c}" endElement="plant" '
              f'endConnector="{p}"/>' for c, p in CONTROLLER_TO_PLANT]
    ssd = "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssd:SystemStructureDescription {SSD_NS} version="1.0" name="wmpc_signal_loop">',
        '  <ssd:System name="loop" description="FMI 2.0 plant and the signal-level NMPC vECU">',
        "    <ssd:Elements>",
        '      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/plant.fmu">',
        "        <ssd:Connectors>", *plant_conn, "        </ssd:Connectors>",
        '        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/start.ssv"/></ssd:ParameterBindings>',
        "      </ssd:Component>",
        '      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="resources/controller.fmu">',
        "        <ssd:Connectors>", *ctrl_conn, "        </ssd:Connectors>",
        "      </ssd:Component>",
        "    </ssd:Elements>",
        "    <ssd:Connections>", *conns, "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0" stopTime="{float(stop_time)!r}"/>',
        "</ssd:SystemStructureDescription>", ""])
    ssv = "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssv:ParameterSet {SSV_NS} version="1.0" name="start">', "  <ssv:Parameters>",
        *(f'    <ssv:Parameter name={quoteattr("plant." + k)}><ssv:Real value="{float(v)!r}"/></ssv:Parameter>'
          for k, v in x0.items()),
        "  </ssv:Parameters>", "</ssv:ParameterSet>", ""])
    with tempfile.TemporaryDirectory(prefix="wmpc_ssp_") as tmp:
        root = Path(tmp)
        (root / "resources").mkdir()
        shutil.copyfile(plant_fmu, root / "resources" / "plant.fmu")
        shutil.copyfile(controller_fmu, root / "resources" / "controller.fmu")
        (root / "resources" / "start.ssv").write_text(ssv)
        (root / "SystemStructure.ssd").write_text(ssd)
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(q for q in root.rglob("*") if q.is_file()):
                z.write(p, p.relative_to(root).as_posix())
    return path


# ---------------------------------------------------------------------------------------------- SSP 2.0: the bus

#: SSP 2.0 keeps the SSP 1.0 namespaces (the standard's 2.0 schemas target ``http://ssp-standard.org/SSP1/...``)
#: and says ``version="2.0"``
SSP2_VERSION = "2.0"
#: the four members of an LS-BUS terminal, node side -> bus side (what the node sends goes to the bus's Rx)
TERMINAL_LINKS = (("Tx_Data", "Rx_Data"), ("Tx_Clock", "Rx_Clock"))


def _mime_types(fmu: Path) -> dict[str, str]:
    """Binary variable name -> its ``mimeType`` (fmpy's model description does not keep it)."""
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return {e.get("name"): e.get("mimeType", "application/octet-stream") for e in root.iter("Binary")}


def _fmu_connectors(fmu: Path, names: list[str]) -> list[str]:
    """``<ssd:Connector>`` rows for ``names`` of ``fmu`` (kind from the causality, type from the variable).

    Raises:
        ConfigError: a name that is not a variable of the FMU.
    """
    from fmpy import read_model_description

    from ..errors import ConfigError

    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    mime = _mime_types(fmu)
    rows = []
    for n in names:
        v = by_name.get(n)
        if v is None:
            raise ConfigError(f"{fmu}: no variable {n!r} for an SSP connector")
        kind = {"input": "input", "output": "output", "parameter": "parameter"}.get(v.causality, "output")
        if v.type == "Binary":
            typ = f"<ssc:Binary mime-type={quoteattr(mime[n])}/>"
        elif v.type == "Clock":
            typ = ""  # SSP has no Clock type element: the connector's type is the FMU variable's (a Clock)
        elif v.type in ("Float64", "Float32", "Real"):
            typ = "<ssc:Real/>"
        elif v.type == "String":
            typ = "<ssc:String/>"
        elif v.type == "Boolean":
            typ = "<ssc:Boolean/>"
        else:
            typ = "<ssc:Integer/>"
        rows.append(f"          <ssd:Connector name={quoteattr(n)} kind=\"{kind}\">{typ}</ssd:Connector>")
    return rows


def write_bus_loop_ssp(path: str | Path, nodes: dict[str, Path], bus_fmu: str | Path, *,
                       parameters: dict[str, dict[str, float]] | None = None, stop_time: float = 60.0,
                       outputs: dict[str, list[str]] | None = None) -> Path:
    """Write the bus loop as an SSP 2.0 package (``.ssp``): every node FMU's ``CAN`` terminal wired to its
    port of the bus-simulation FMU (:mod:`wmpc_fmi.export.bus_fmu`), each terminal as its four connections
    (SSP has no terminals): node ``CAN.Tx_Data``/``Tx_Clock`` -> bus ``<Port>.Rx_Data``/``Rx_Clock``, bus
    ``<Port>.Tx_Data``/``Tx_Clock`` -> node ``CAN.Rx_Data``/``Rx_Clock``.

    Args:
        nodes: bus port name (``Plant``, ``Policy``, ``Controller``) -> node FMU; component ``port.lower()``.
        bus_fmu: the bus FMU with a port per key of ``nodes``; component ``bus``.
        parameters: component -> parameter -> value (Real), in ``resources/start.ssv`` bound to the SSD.
        stop_time: the DefaultExperiment's stop time [s].
        outputs: component -> output variables to declare as connectors too (for tools that list them).

    Returns:
        ``path``.

    Raises:
        ConfigError: a node without the CAN terminal, a bus without a node's port, a variable not in the FMU.
    """
    path = Path(path)
    comps, conns = [], []
    bus_fmu = Path(bus_fmu)
    bus_names = []
    for port, fmu in nodes.items():
        comp = port.lower()
        names = [f"CAN.{m}" for m in ("Rx_Data", "Rx_Clock", "Tx_Data", "Tx_Clock")] + list((outputs or {}).get(comp, ()))
        names += sorted((parameters or {}).get(comp, {}))
        comps.append((comp, Path(fmu), names))
        for node_m, bus_m in TERMINAL_LINKS:
            conns.append((comp, f"CAN.{node_m}", "bus", f"{port}.{bus_m}"))
            conns.append(("bus", f"{port}.{node_m}", comp, f"CAN.{bus_m}"))
        bus_names += [f"{port}.{m}" for m in ("Rx_Data", "Rx_Clock", "Tx_Data", "Tx_Clock")]
    # the bus first: fmu-manipulation-toolbox's runtime sweeps the FMUs in this order in each event iteration and
    # sets an FMU's clocked inputs only from the output clocks read before it (export/loop_container.py)
    comps.insert(0, ("bus", bus_fmu, bus_names))
    elements = []
    for comp, fmu, names in comps:
        elements += [f'      <ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" '
                     f'source="resources/{fmu.name}">', "        <ssd:Connectors>", *_fmu_connectors(fmu, names),
                     "        </ssd:Connectors>"]
        if (parameters or {}).get(comp):
            elements.append('        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/start.ssv" '
                            f'prefix="{comp}."/></ssd:ParameterBindings>')
        elements.append("      </ssd:Component>")
    rows = [f'      <ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" endConnector="{d}"/>'
            for a, b, c, d in conns]
    ssd = "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssd:SystemStructureDescription {SSD_NS} version="{SSP2_VERSION}" name="wmpc_bus_loop" '
        'generationTool="wmpc-fmi">',
        '  <ssd:System name="loop" description="plant, policy and NMPC vECUs on the CAN bus-simulation FMU '
        '(FMI-LS-BUS terminals as their four connections each)">',
        "    <ssd:Elements>", *elements, "    </ssd:Elements>",
        "    <ssd:Connections>", *rows, "    </ssd:Connections>",
        "  </ssd:System>",
        f'  <ssd:DefaultExperiment startTime="0" stopTime="{float(stop_time)!r}"/>',
        "</ssd:SystemStructureDescription>", ""])
    ssv = "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<ssv:ParameterSet {SSV_NS} version="{SSP2_VERSION}" name="start">', "  <ssv:Parameters>",
        *(f'    <ssv:Parameter name={quoteattr(comp + "." + k)}><ssv:Real value="{float(v)!r}"/></ssv:Parameter>'
          for comp, values in (parameters or {}).items() for k, v in values.items()),
        "  </ssv:Parameters>", "</ssv:ParameterSet>", ""])
    with tempfile.TemporaryDirectory(prefix="wmpc_ssp2_") as tmp:
        root = Path(tmp)
        (root / "resources").mkdir()
        for _, fmu, _ in comps:
            shutil.copyfile(fmu, root / "resources" / fmu.name)
        if parameters:
            (root / "resources" / "start.ssv").write_text(ssv)
        (root / "SystemStructure.ssd").write_text(ssd)
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(q for q in root.rglob("*") if q.is_file()):
                z.write(p, p.relative_to(root).as_posix())
    return path


def check_ssp2(path: str | Path) -> list[str]:
    """Problems of an SSP 2.0 bus loop (empty: none).

    No package reachable here ships the SSP 2.0 schemas (fmpy ships SSP 1.0's, fmu-manipulation-toolbox none;
    docs/vecu.md), so the check is: ``SystemStructure.ssd`` at the root says ``version="2.0"``; with the version set to
    1.0 it is valid against fmpy's SSP 1.0 XSDs (xmlschema; SSP 2.0 keeps the SSD's namespaces, elements and
    attributes that this file uses); every component's source is in the archive; every connector names a
    variable of its FMU with the kind of its causality; every connection joins an output to an input of the
    same type (Binary with Binary of the same mimeType, Clock with Clock) and every input has one source.
    """
    import xml.etree.ElementTree as ET

    import xmlschema
    from fmpy import read_model_description

    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    problems = []
    path = Path(path)
    with zipfile.ZipFile(path) as z, tempfile.TemporaryDirectory(prefix="wmpc_ssp2_check_") as tmp:
        if "SystemStructure.ssd" not in z.namelist():
            return [f"{path}: no SystemStructure.ssd at the root"]
        text = z.read("SystemStructure.ssd").decode()
        root = ET.fromstring(text)
        if root.get("version") != SSP2_VERSION:
            problems.append(f"{path}: SystemStructure.ssd version={root.get('version')!r}; expected {SSP2_VERSION!r}")
        import fmpy

        schema = xmlschema.XMLSchema(str(Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"))
        as_v1 = text.replace(f'version="{SSP2_VERSION}"', 'version="1.0"', 1)
        problems += [f"SystemStructure.ssd: {e.reason} at {e.path}" for e in schema.iter_errors(as_v1)]
        variables, kinds, mimes = {}, {}, {}
        for comp in root.iter(f"{{{ns['ssd']}}}Component"):
            name, src = comp.get("name"), comp.get("source", "")
            if src not in z.namelist():
                problems.append(f"component {name}: source {src!r} not in the archive")
                continue
            z.extract(src, tmp)
            md = read_model_description(str(Path(tmp) / src))
            mv = {v.name: v for v in md.modelVariables}
            mimes.update({(name, k): m for k, m in _mime_types(Path(tmp) / src).items()})
            for c in comp.iter(f"{{{ns['ssd']}}}Connector"):
                v = mv.get(c.get("name"))
                if v is None:
                    problems.append(f"component {name}: connector {c.get('name')!r} is no variable of {src}")
                    continue
                if c.get("kind") != v.causality:
                    problems.append(f"component {name}: connector {v.name} kind={c.get('kind')!r}, the FMU's "
                                    f"causality {v.causality!r}")
                variables[(name, v.name)] = v
                kinds[(name, v.name)] = v.causality
        sources = {}
        for conn in root.iter(f"{{{ns['ssd']}}}Connection"):
            a = (conn.get("startElement"), conn.get("startConnector"))
            b = (conn.get("endElement"), conn.get("endConnector"))
            va, vb = variables.get(a), variables.get(b)
            if va is None or vb is None:
                problems.append(f"connection {a} -> {b}: an end is not a declared connector")
                continue
            if (kinds[a], kinds[b]) != ("output", "input"):
                problems.append(f"connection {a} -> {b}: {kinds[a]} -> {kinds[b]}; expected output -> input")
            if va.type != vb.type or (va.type == "Binary" and mimes.get(a) != mimes.get(b)):
                problems.append(f"connection {a} -> {b}: {va.type} to {vb.type}")
            if b in sources:
                problems.append(f"connection {a} -> {b}: the input already has the source {sources[b]}")
            sources[b] = a
    return problems
