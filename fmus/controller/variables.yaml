# Variables of the controller vECU FMU (WmpcController), in value-reference order from 1 (0 is time).
# key: the C macro VR_<KEY> of App.c and the FMI name unless `name` is given.
# type: Float64 | Int32 | UInt32 | Boolean | String | Binary | Clock
# causality/variability as FMI 3.0; `start: options` takes the default of
# wmpc_fmi.can.nodes.ControllerOptions (one source for the fault handling), `start: catalog_default` the
# catalog's default set, `start: reference` the resource file name, `start: assumptions` what the package assumes
# (its manifest's "assumptions").
variables:
  - {key: can_rx_data, name: CAN.Rx_Data, type: Binary, causality: input, variability: discrete, clocks: can_rx_clock,
     description: "LS-BUS operations the bus delivers (CAN transmit of the other nodes, confirm)"}
  - {key: can_rx_clock, name: CAN.Rx_Clock, type: Clock, causality: input, variability: discrete,
     description: "ticks when CAN.Rx_Data holds operations"}
  - {key: can_tx_data, name: CAN.Tx_Data, type: Binary, causality: output, variability: discrete, clocks: can_tx_clock,
     description: "LS-BUS operations of this node (CAN transmit of ActuatorCmd, NmpcStatus, NmpcDiag; Format Error)"}
  - {key: can_tx_clock, name: CAN.Tx_Clock, type: Clock, causality: output, variability: discrete,
     description: "triggered output clock: ticks at the end of a step that sent something"}
  - {key: select_timeout_s, type: Float64, causality: parameter, variability: fixed, unit: s, start: options,
     min: 0.02, max: 600, description: "without a valid WeightSelect for this long the node falls back to the start set"}
  - {key: select_overdue_s, type: Float64, causality: parameter, variability: fixed, unit: s, start: options,
     min: 0.02, max: 600, description: "a selection older than this is reported as HOLD (<= select_timeout_s)"}
  - {key: stale_max_s, type: Float64, causality: parameter, variability: fixed, unit: s, start: options,
     min: 0.02, max: 60, description: "a vehicle state older than this latches the blind safe stop"}
  - {key: safe_stop_decel, type: Float64, causality: parameter, variability: fixed, unit: m/s2, start: options,
     min: 0.1, max: 15, description: "deceleration of the node's safe stop when the driver gives none"}
  - {key: start_set, type: Int32, causality: parameter, variability: fixed, start: catalog_default, min: 0,
     description: "catalog set that drives before the first valid selection and after a fallback"}
  - {key: reference_file, type: String, causality: parameter, variability: fixed, start: reference,
     description: "reference trajectory (s,x,y,psi,v CSV): a file in resources/ or an absolute path"}
  - {key: secoc_key_actuator_cmd, type: String, causality: parameter, variability: fixed, start: secoc_off,
     description: "SecOC AES-128 key of ActuatorCmd (32 hex digits; empty: SecOC off, unsafe): the node authenticates its commands"}
  - {key: secoc_key_weight_select, type: String, causality: parameter, variability: fixed, start: secoc_off,
     description: "SecOC AES-128 key of WeightSelect (32 hex digits; empty: not verified, unsafe)"}
  - {key: accel_cmd, type: Float64, causality: output, variability: discrete, unit: m/s2, description: "ActuatorCmd.AccelReq sent"}
  - {key: steer_rate_cmd, type: Float64, causality: output, variability: discrete, unit: rad/s, description: "ActuatorCmd.SteerRateReq sent"}
  - {key: solver_status, type: Int32, causality: output, variability: discrete, description: "NmpcStatus.StepStatus (enum wmpc_status)"}
  - {key: step_status, type: Int32, causality: output, variability: discrete, description: "status the NMPC step returned (-1 before one)"}
  - {key: qp_iter, type: Int32, causality: output, variability: discrete, description: "HPIPM iterations of the last step"}
  - {key: solve_time_ms, type: Float64, causality: output, variability: discrete, unit: ms, description: "wall time of the last NMPC step"}
  - {key: qp_time_ms, type: Float64, causality: output, variability: discrete, unit: ms, description: "QP part of it"}
  - {key: solve_time_max_ms, type: Float64, causality: output, variability: discrete, unit: ms, description: "slowest step so far"}
  - {key: solve_time_total_ms, type: Float64, causality: output, variability: discrete, unit: ms, description: "sum of the step times"}
  - {key: lat_dev, type: Float64, causality: output, variability: discrete, unit: m, description: "lateral deviation at the projection (of the state the node holds)"}
  - {key: vel_dev, type: Float64, causality: output, variability: discrete, unit: m/s, description: "velocity deviation at the projection"}
  - {key: v_ref, type: Float64, causality: output, variability: discrete, unit: m/s, description: "reference speed at the projection"}
  - {key: path_s, type: Float64, causality: output, variability: discrete, unit: m, description: "arc length of the projection"}
  - {key: near_index, type: Int32, causality: output, variability: discrete, description: "reference point nearest to the pose (-1 before a step)"}
  - {key: ref_end, type: Boolean, causality: output, variability: discrete, description: "the window ran past the end of an open reference"}
  - {key: active_set, type: Int32, causality: output, variability: discrete, description: "catalog set in use"}
  - {key: node_state, type: Int32, causality: output, variability: discrete, description: "NmpcDiag.NodeState: 0 normal, 1 extrapolating, 2 safe stop, 3 no state"}
  - {key: select_state, type: Int32, causality: output, variability: discrete, description: "NmpcDiag.SelectState: 0 default, 1 valid, 2 hold, 3 fallback"}
  - {key: cmd_mode, type: Int32, causality: output, variability: discrete, description: "ActuatorCmd.CmdMode: 0 NMPC, 1 fallback plan, 2 safe stop"}
  - {key: safe_stop, type: Boolean, causality: output, variability: discrete, description: "the safe stop is latched"}
  - {key: safe_stop_cycle, type: Int32, causality: output, variability: discrete, description: "cycle the safe stop latched in (-1: none)"}
  - {key: rejected_frames, type: Int32, causality: output, variability: discrete, description: "frames rejected since the start (all reasons)"}
  - {key: rejected_crc, type: Int32, causality: output, variability: discrete, description: "rejected: E2E CRC"}
  - {key: rejected_counter, type: Int32, causality: output, variability: discrete, description: "rejected: E2E counter (repeated, wrong sequence)"}
  - {key: rejected_length, type: Int32, causality: output, variability: discrete, description: "rejected: frame length"}
  - {key: rejected_hash, type: Int32, causality: output, variability: discrete, description: "rejected: WeightSelect for another catalog"}
  - {key: rejected_range, type: Int32, causality: output, variability: discrete, description: "rejected: set index not in the catalog"}
  - {key: rejected_secoc_mac, type: Int32, causality: output, variability: discrete, description: "rejected: SecOC MAC does not verify"}
  - {key: rejected_secoc_freshness, type: Int32, causality: output, variability: discrete, description: "rejected: SecOC authentic but not fresh (replayed)"}
  - {key: fallbacks, type: Int32, causality: output, variability: discrete, description: "times the node fell back to the start set"}
  - {key: selections, type: Int32, causality: output, variability: discrete, description: "valid selections applied"}
  - {key: extrapolated_cycles, type: Int32, causality: output, variability: discrete, description: "cycles driven on a partly stale state"}
  - {key: stale_cycles, type: Int32, causality: output, variability: discrete, description: "cycles since the last complete fresh state (255: none yet)"}
  - {key: format_errors, type: Int32, causality: output, variability: discrete, description: "malformed LS-BUS operations received (each answered with a Format Error)"}
  - {key: frames_dropped, type: Int32, causality: output, variability: discrete, description: "frames that found no room in the node's fixed buffers"}
  - {key: frames_received, type: Int32, causality: output, variability: discrete, description: "CAN transmit operations received"}
  - {key: saturated_signals, type: Int32, causality: output, variability: discrete, description: "signals clipped to their DBC range when sent"}
  - {key: n_sets, type: Int32, causality: output, variability: constant, start: n_sets, description: "sets of the compiled-in catalog"}
  - {key: catalog_hash32, type: UInt32, causality: output, variability: constant, start: hash32, description: "first 32 bits of the catalog hash (WeightSelect.CatalogHash)"}
  - {key: catalog_hash, type: String, causality: output, variability: constant, start: catalog_hash, description: "SHA-256 of the compiled-in catalog table"}
  - {key: x_seen_0, name: x_seen.x, type: Float64, causality: output, variability: discrete, unit: m, description: "state the NMPC stepped on: x"}
  - {key: x_seen_1, name: x_seen.y, type: Float64, causality: output, variability: discrete, unit: m, description: "y"}
  - {key: x_seen_2, name: x_seen.psi, type: Float64, causality: output, variability: discrete, unit: rad, description: "heading (unwrapped)"}
  - {key: x_seen_3, name: x_seen.v_lon, type: Float64, causality: output, variability: discrete, unit: m/s, description: "v_lon"}
  - {key: x_seen_4, name: x_seen.v_lat, type: Float64, causality: output, variability: discrete, unit: m/s, description: "v_lat"}
  - {key: x_seen_5, name: x_seen.r, type: Float64, causality: output, variability: discrete, unit: rad/s, description: "yaw rate"}
  - {key: x_seen_6, name: x_seen.delta, type: Float64, causality: output, variability: discrete, unit: rad, description: "steering angle"}
  - {key: x_seen_7, name: x_seen.a, type: Float64, causality: output, variability: discrete, unit: m/s2, description: "acceleration state (the averaged command)"}
  - {key: model_delay_s, type: Float64, causality: parameter, variability: fixed, unit: s, start: assumptions,
     min: 0, max: 2.5, description: "actuator delay the controller compensates (wmpc_delay.c; the catalog's assumptions)"}
