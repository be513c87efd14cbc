<?xml version="1.0" encoding="UTF-8"?>
<!-- One CAN bus terminal per FMI-LS-BUS 1.0.0 (network terminal, transceiver matching rule). -->
<fmiTerminalsAndIcons fmiVersion="3.0">
  <Terminals>
    <Terminal terminalKind="org.fmi-ls-bus.network-terminal" name="CAN" matchingRule="org.fmi-ls-bus.transceiver"
              description="Classic CAN at 500 kbit/s carrying the frames of wmpc_vehicle.dbc">
      <TerminalMemberVariable variableName="CAN.Rx_Data" memberName="Rx_Data" variableKind="signal"/>
      <TerminalMemberVariable variableName="CAN.Tx_Data" memberName="Tx_Data" variableKind="signal"/>
      <TerminalMemberVariable variableName="CAN.Rx_Clock" memberName="Rx_Clock" variableKind="signal"/>
      <TerminalMemberVariable variableName="CAN.Tx_Clock" memberName="Tx_Clock" variableKind="signal"/>
    </Terminal>
  </Terminals>
</fmiTerminalsAndIcons>
