"""The closed loop as an SSP 1.0 package: ``SystemStructure.ssd`` with the FMUs under ``resources/`` and the
start values as a parameter set (``resources/start.ssv``), for FMI 2.0 tools that run SSPs (``fmpy.ssp``).

:func:`write_signal_loop_ssp` wires the FMI 2.0 plant FMU (``wmpc fmu build``) and the signal-level controller
FMU (``build_controller_fmu(..., ControllerFmuOptions(fmi_version=2))``): the plant's states to the state
signals of the controller's inputs, its ``AccelReq``/``SteerRateReq`` to the plant's ``a_req``/``delta_dot``.
SSP has no terminals and SSP 1.0 no Binary or Clock connectors, so this is the signal-level loop; the bus
loop of LS-BUS FMUs needs SSP 2.0 (not written here).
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
