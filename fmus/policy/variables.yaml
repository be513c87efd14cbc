# Variables of the policy vECU FMU (WmpcPolicy), in value-reference order from 1 (0 is time).
# key: the C macro VR_<KEY> of App.c and the FMI name unless `name` is given.
# type: Float64 | Int32 | UInt32 | Boolean | String | Binary | Clock
# causality/variability as FMI 3.0; `start: reference` is the resource file name, `start: policy` a fact of
# the compiled policy (catalog hash and size, ONNX hash).
variables:
  - {key: can_rx_data, name: CAN.Rx_Data, type: Binary, causality: input, variability: discrete, clocks: can_rx_clock,
     description: "LS-BUS operations the bus delivers (CAN transmit of the other nodes, confirm)"}
  - {key: can_rx_clock, name: CAN.Rx_Clock, type: Clock, causality: input, variability: discrete,
     description: "ticks when CAN.Rx_Data holds operations"}
  - {key: can_tx_data, name: CAN.Tx_Data, type: Binary, causality: output, variability: discrete, clocks: can_tx_clock,
     description: "LS-BUS operations of this node (CAN transmit of WeightSelect; Format Error)"}
  - {key: can_tx_clock, name: CAN.Tx_Clock, type: Clock, causality: output, variability: discrete,
     description: "triggered output clock: ticks at the end of a step that sent something"}
  - {key: reference_file, type: String, causality: parameter, variability: fixed, start: reference,
     description: "the policy's reference (s,x,y,v,yaw_rate CSV): a file in resources/ or an absolute path"}
  - {key: secoc_key_weight_select, type: String, causality: parameter, variability: fixed, start: secoc_off,
     description: "SecOC AES-128 key of WeightSelect (32 hex digits; empty: not authenticated, unsafe)"}
  - {key: set_index, type: Int32, causality: output, variability: discrete,
     description: "WeightSelect.SetIndex last sent (-1 before the first decision)"}
  - {key: decisions, type: Int32, causality: output, variability: discrete, description: "decisions of the policy so far"}
  - {key: refused, type: Int32, causality: output, variability: discrete,
     description: "observations the policy refused (not finite): the last decision was held"}
  - {key: path_s, type: Float64, causality: output, variability: discrete, unit: m,
     description: "arc length of the car's projection at the last decision"}
  - {key: obs_v, type: Float64, causality: output, variability: discrete, unit: m/s, description: "observation: speed at the last decision"}
  - {key: obs_rms_lat, type: Float64, causality: output, variability: discrete, unit: m,
     description: "observation: RMS lateral deviation of the interval before the last decision"}
  - {key: obs_rms_vel, type: Float64, causality: output, variability: discrete, unit: m/s,
     description: "observation: RMS velocity deviation of the interval before the last decision"}
  - {key: rejected_frames, type: Int32, causality: output, variability: discrete, description: "frames rejected since the start (all reasons)"}
  - {key: rejected_crc, type: Int32, causality: output, variability: discrete, description: "rejected: E2E CRC"}
  - {key: rejected_counter, type: Int32, causality: output, variability: discrete, description: "rejected: E2E counter (repeated, wrong sequence)"}
  - {key: rejected_length, type: Int32, causality: output, variability: discrete, description: "rejected: frame length"}
  - {key: format_errors, type: Int32, causality: output, variability: discrete, description: "malformed LS-BUS operations answered with Format Error"}
  - {key: frames_received, type: Int32, causality: output, variability: discrete, description: "CAN transmit operations received"}
  - {key: frames_dropped, type: Int32, causality: output, variability: discrete, description: "frames dropped (Rx queue or Tx buffer full)"}
  - {key: n_sets, type: Int32, causality: output, variability: constant, start: policy, description: "catalog sets the policy chooses from"}
  - {key: catalog_hash32, type: UInt32, causality: output, variability: constant, start: policy,
     description: "WeightSelect.CatalogHash: first 32 bits of the catalog's SHA-256"}
  - {key: catalog_hash, type: String, causality: output, variability: constant, start: policy, description: "SHA-256 of the catalog the policy was trained for"}
  - {key: onnx_sha256, type: String, causality: output, variability: constant, start: policy, description: "SHA-256 of the ONNX file compiled in"}
