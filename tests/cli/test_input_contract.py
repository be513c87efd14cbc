"""The CLI's input contract (docs/input_contract.md), as a table: every bad input of every command exits 2 with
one line naming what is wrong, no traceback, and before anything is built, solved, spawned or driven.

Each row is ``(argv, needle)``: ``argv`` may name the files of :func:`files` as ``{name}``; the run must exit 2,
print no traceback, end its stderr on one ``wmpc ...: error: ...`` line containing ``needle``, and call none
of the expensive functions (:data:`TRIPWIRES` raise if called). The rows are what a careless user, a typo and
a hostile file give. Everything runs in this process (``wmpc_fmi.cli.main``), in a few seconds.
"""

from __future__ import annotations

import json
import shutil
from importlib import resources

import numpy as np
import pytest

from wmpc_fmi.cli import main

#: what must not run before the inputs are checked: (module, attribute)
TRIPWIRES = [
    ("wmpc_fmi.can.artifacts", "prepare"),
    ("wmpc_fmi.can.scenario", "run_scenario"),
    ("wmpc_fmi.can.scenario", "run_folder"),
    ("wmpc_fmi.can.plot", "plot_replay"),
    ("wmpc_fmi.sim", "run_lap"),
    ("wmpc_fmi.sim", "make_plant"),
    ("wmpc_fmi.export.fmu", "build_fmu"),
    ("wmpc_fmi.export.controller", "export_controller"),
    ("wmpc_fmi.export.controller", "demo_run"),
    ("wmpc_fmi.export.controller_fmu", "build_controller_fmu"),
    ("wmpc_fmi.export.controller_fmu", "cached_controller_fmu"),
    ("wmpc_fmi.export.plant_fmu3", "cached_plant_fmu3"),
    ("wmpc_fmi.export.ssp", "write_signal_loop_ssp"),
    ("wmpc_fmi.mobo.executor", "make_executor"),
    ("wmpc_fmi.mobo.run", "versus"),
    ("wmpc_fmi.mobo.recheck", "recheck"),
    ("wmpc_fmi.mobo.plots", "plot_run"),
    ("wmpc_fmi.mobo.reduce", "reduce_run"),
    ("wmpc_fmi.mobo.certify", "certify_catalog"),
    ("wmpc_fmi.mobo.compare", "compare_catalogs"),
    ("wmpc_fmi.rl.train", "make_vec_env"),
    ("wmpc_fmi.rl.fqi", "collect"),
    ("wmpc_fmi.rl.evaluate", "evaluate"),
    ("wmpc_fmi.rl.evaluate", "evaluate_tracks"),
    ("wmpc_fmi.rl.onnx_export", "export_onnx"),
    ("wmpc_fmi.rl.rule_fit", "sweep"),
    ("wmpc_fmi.rl.rule_fit", "fit_rule"),
    ("wmpc_fmi.bench.rl_env", "env_throughput"),
    ("wmpc_fmi.track.plot", "plot_reference"),
    ("wmpc_fmi.export.policy_package", "generate_policy_c"),
    ("wmpc_fmi.export.controller_fmu", "build_controller_fmu"),
    ("wmpc_fmi.rl.envelope", "EnvelopeRun"),
]


def _shipped(name: str) -> str:
    return resources.files("wmpc_fmi.data").joinpath(name).read_text()


def _catalog(**edit) -> str:
    raw = json.loads(_shipped("catalog_default.json"))
    for k, v in edit.items():
        raw[k] = v
    return json.dumps(raw)


def _edited_catalog(drop_hash: bool) -> str:
    """The shipped catalog with set 3's q_v raised by 1 (and its content hash removed)."""
    raw = json.loads(_shipped("catalog_default.json"))
    raw["sets"][3]["theta"][2] += 1.0
    if drop_hash:
        raw.pop("content_hash")
    return json.dumps(raw)


def _vehicle(old: str, new: str) -> str:
    text = _shipped("vehicle_edgar.yaml")
    assert old in text, old
    return text.replace(old, new, 1)


RL_CONFIG = "name: t\nn_envs: 2\ntotal_timesteps: 64\nenv: {tracks: [oval, no_such_track_xyz]}\n"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The inputs the table names, written once: bad ones of every kind, and a few good ones."""
    d = tmp_path_factory.mktemp("inputs")
    text = {
        "catalog_ok.json": _shipped("catalog_default.json"),
        "cat_default_float.json": _catalog(default=2.7),
        "cat_default_str.json": _catalog(default="abc"),
        "cat_default_big.json": _catalog(default=99),
        "cat_default_bool.json": _catalog(default=True),
        "cat_sets_str.json": _catalog(sets="all of them"),
        "cat_sets_empty.json": _catalog(sets=[]),
        "cat_theta_str.json": json.dumps({"sets": [{"theta": ["a"] * 7}]}),
        "cat_theta_short.json": json.dumps({"sets": [{"theta": [1, 2, 3]}]}),
        "cat_theta_oob.json": json.dumps({"sets": [{"theta": [1e9, 1, 15, 4, 300, 1000, 1000]}]}),
        "cat_certified_str.json": json.dumps({"sets": [{"theta": [5, 1, 15, 4, 300, 1000, 1000],
                                                        "certified": "yes"}]}),
        "cat_edited_nohash.json": _edited_catalog(drop_hash=True),
        "cat_edited.json": _edited_catalog(drop_hash=False),
        "cat_uncertified.json": json.dumps({"sets": [{"theta": [5, 1, 15, 4, 300, 1000, 1000]}]}),
        "cat_forged.json": json.dumps({"sets": [{"theta": [5, 1, 15, 4, 300, 1000, 1000], "certified": True}]}),
        "cat_list.json": "[1, 2, 3]",
        "cat_broken.json": '{"sets": [',
        "cat_empty.json": "",
        "cat_6col.csv": "1,2,3,4,5,6\n",
        "cat_nan.csv": "nan,1,15,4,300,1000,1000\n",
        "cat_words.csv": "a,b,c,d,e,f,g\n",
        # scenarios
        # plant perturbations (docs/envelope.md)
        "pert_neg.yaml": "delay_s: -0.1\n",
        "pert_nan.yaml": "noise: {pos_m: .nan}\n",
        "pert_mu0.yaml": "mu_scale: 0\n",
        "pert_key.yaml": "delay: 0.1\n",
        "scn_empty.yaml": "",
        "scn_nocrit.yaml": "track: oval\nduration: 1.0\npolicy: default\n",
        "scn_ok.yaml": "track: oval\nduration: 1.0\npolicy: default\ncriteria: none\n",
        "scn_crit_empty.yaml": "track: oval\ncriteria: {}\n",
        "scn_leaf_crc.yaml": "track: oval\ncriteria: {rejected.crcc: {max: 0}}\n",
        "scn_leaf_bus.yaml": "track: oval\ncriteria: {bus.load.totl: {max: 0.5}}\n",
        "scn_leaf_plant.yaml": "track: oval\ncriteria: {plant.no_such_counter: {max: 0}}\n",
        "scn_group.yaml": "track: oval\ncriteria: {bus.load: {max: 0.5}}\n",
        "scn_root.yaml": "track: oval\ncriteria: {max_lateral: {max: 2}}\n",
        "scn_op.yaml": "track: oval\ncriteria: {max_abs_lat_m: {below: 2}}\n",
        "scn_nan.yaml": "track: oval\ncriteria: {max_abs_lat_m: {max: .nan}}\n",
        "scn_seed.yaml": "track: oval\ncriteria: none\nfaults: [{type: loss, messages: [VehMotion], rate: 0.1, "
                         "seed: -1}]\n",
        "scn_rate.yaml": "track: oval\ncriteria: none\nfaults: [{type: loss, messages: [VehMotion], rate: 1.5}]\n",
        "scn_msgs.yaml": "track: oval\ncriteria: none\nfaults: [{type: loss, messages: 5, rate: 0.1}]\n",
        "scn_msg_name.yaml": "track: oval\ncriteria: none\nfaults: [{type: loss, messages: [VehMotoin]}]\n",
        "scn_fault_type.yaml": "track: oval\ncriteria: none\nfaults: [{type: explode}]\n",
        "scn_long.yaml": "track: oval\ncriteria: none\nduration: 1.0e+9\n",
        "scn_laps.yaml": "track: oval\ncriteria: none\nlaps: 1.0e+6\n",
        "scn_dur_str.yaml": "track: oval\ncriteria: none\nduration: ten\n",
        "scn_track.yaml": "track: no_such_track_xyz\ncriteria: none\n",
        "scn_start.yaml": "track: oval\ncriteria: none\nstart_index: 999999\n",
        "scn_policy.yaml": "track: oval\ncriteria: none\npolicy: bogus\n",
        "scn_policy_missing.yaml": "track: oval\ncriteria: none\npolicy: missing.onnx\n",
        "scn_policy_random.yaml": "track: oval\ncriteria: none\npolicy: {random_onnx}\n",
        "scn_policy_unhashed.yaml": "track: oval\ncriteria: none\npolicy: {unhashed_onnx}\n",
        "scn_policy_const.yaml": "track: oval\ncriteria: none\npolicy: constant:x\n",
        "scn_typo.yaml": "track: oval\ncriteria: none\nduraton: 5\n",
        "scn_list.yaml": "- track: oval\n",
        "scn_syntax.yaml": "track: [oval\n",
        "scn_usage.yaml": "track: oval\ncriteria: none\ntrack_options: {usage_lat: 2}\n",
        "scn_ctrl.yaml": "track: oval\ncriteria: none\ncontroller: {stale_max_s: .inf}\n",
        "scn_bus.yaml": "track: oval\ncriteria: none\nbus: {interface: nonsense}\n",
        "scn_logs.yaml": "track: oval\ncriteria: none\nlogs: [mp4]\n",
        # vehicles
        "veh_syntax.yaml": _vehicle("chassis:", "chassis: ["),
        "veh_string.yaml": _vehicle("  m: ", "  m: heavy #"),
        "veh_negative.yaml": _vehicle("  m: ", "  m: -5 #"),
        "veh_empty.yaml": "",
        "veh_list.yaml": "- 1\n",
        "veh_unknown.yaml": _shipped("vehicle_edgar.yaml") + "wings: 2\n",
        # pipeline files naming a vehicle (checked before any stage is built or run)
        "pipe_veh_string.yaml": "vehicle: veh_string.yaml\n",
        "pipe_veh_negative.yaml": "vehicle: veh_negative.yaml\n",
        "pipe_veh_syntax.yaml": "vehicle: veh_syntax.yaml\n",
        "pipe_veh_unknown.yaml": "vehicle: veh_unknown.yaml\n",
        "pipe_veh_missing.yaml": "vehicle: no_such_car.yaml\n",
        "pipe_veh_number.yaml": "vehicle: 5\n",
        # policies, logs, tracks, configs
        "random.pt": "not a torch file",
        "random.zip": "PK not a zip",
        "random.blf": "LOGG" + "x" * 200,
        "random.asc": "",
        "random.npz": "no",
        "random.fmu": "no",
        "rl_badtrack.yaml": RL_CONFIG,
        "rl_unknown_key.yaml": "name: t\nn_envz: 2\n",
        "mobo_bad.yaml": "name: t\nbudgett: {}\n",
        "track_bad.csv": "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,4,4\n1,nan,4,4\n",
        "map_bad.yaml": "inputs: [\n",
        "scn_name.yaml": "name: ../../evil\ntrack: oval\ncriteria: none\n",
        "scn_socketcan.yaml": "track: oval\ncriteria: none\nbus: {interface: socketcan, channel: nonexist0}\n",
        "scn_equals.yaml": "track: oval\ncriteria: {safe_stop: {equals: [1]}}\n",
        "scn_short.yaml": "track: oval\ncriteria: none\nduration: 0.001\n",
        "scn_const_big.yaml": "track: oval\ncriteria: none\npolicy: constant:999\n",
        "rl_envs.yaml": "name: t\nn_envs: 100000\n",
        "rl_steps.yaml": "name: t\ntotal_timesteps: 1000000000000000\n",
        "rl_seed.yaml": "name: t\nseed: -1\n",
        "rl_name.yaml": "name: ../evil\n",
        "mobo_budget.yaml": "name: t\ntracks: [oval]\nbudget: {n_initial: 1000000000}\n",
        "mobo_seed.yaml": "name: t\ntracks: [oval]\nseed: -1\n",
        "mobo_name.yaml": "name: ../../evil\ntracks: [oval]\n",
        "mobo_track.yaml": "name: t\ntracks: [oval, no_such_track_xyz]\n",
        "variant_name.yaml": "model_name: 5\n",
        "cat_prov_usage.json": json.dumps({"sets": [{"theta": [5, 1, 15, 4, 300, 1000, 1000]}],
                                          "provenance": {"certification": {"track_options": {"usage_lat": "x"}}}}),
        "cat_prov_certs.json": json.dumps({"sets": [{"theta": [5, 1, 15, 4, 300, 1000, 1000]}],
                                          "provenance": {"certifications": "x"}}),
    }
    for name, body in text.items():
        (d / name).write_text(body)
    (d / "random.onnx").write_bytes(b"\x08\x07garbage")
    for name in ("bin.yaml", "bin.json", "bin.csv", "bin_vehicle.yaml", "bin_map.yaml", "bin_config.yaml",
                 "bin_track.csv"):
        (d / name).write_bytes(b"\xff\xfe\x00garbage\x80\x81")  # not UTF-8
    (d / "deep.json").write_text("[" * 100000 + "]" * 100000)
    (d / "deep_track.json").write_text("[" * 100000 + "]" * 100000)
    (d / "deep.yaml").write_text("a: " + "[" * 10000 + "]" * 10000 + "\n")
    (d / "random2.blf").write_bytes(np.random.default_rng(0).bytes(4096))
    import onnx

    model = onnx.load(str(resources.files("wmpc_fmi.data").joinpath("policy.onnx")))
    del model.metadata_props[:]
    onnx.save(model, str(d / "unhashed.onnx"))
    for name in ("scn_policy_random.yaml", "scn_policy_unhashed.yaml"):
        p = d / name
        p.write_text(p.read_text().replace("{random_onnx}", str(d / "random.onnx"))
                     .replace("{unhashed_onnx}", str(d / "unhashed.onnx")))
    (d / "empty_run").mkdir()
    (d / "a_file").write_text("x")
    (d / "scn_dir").mkdir()
    shutil.copy(d / "scn_ok.yaml", d / "scn_dir" / "s.yaml")
    (d / "scn_bad_dir").mkdir()
    for name in ("scn_ok.yaml", "scn_seed.yaml", "scn_nocrit.yaml"):
        shutil.copy(d / name, d / "scn_bad_dir" / name)
    (d / "empty_dir").mkdir()
    np.savez(d / "tiny.npz", a=np.zeros(1))
    return d


F = "{a_file}"   # an existing file where a folder belongs
NF = "{a_file}/sub"  # a folder below a file
CAT = "{catalog_ok.json}"
SCN = "{scn_nocrit.yaml}"

_LAP = ["lap", "--track", "oval", "--out", "{tmp}/lap"]
_SIL = ["sil", "run", "--out", "{tmp}/sil", "--scenario"]
_FQI = ["rl", "fqi", "--config", "training/rl_quick.yaml", "--out", "{tmp}/fqi"]
_EVAL = ["rl", "evaluate", "--policy", "{random.zip}", "--track", "oval", "--out", "{tmp}/ev"]
_CERT = ["catalog", "certify", CAT, "--track", "oval", "-o", "{tmp}/c.json"]
_CMP = ["catalog", "compare", CAT, "--track", "oval"]
_FMU = ["fmu", "build", "-o", "{tmp}/fmu"]
_EXP = ["export", "controller", "--catalog", CAT, "-o", "{tmp}/pkg"]
_MOBO = ["mobo", "run", "--config", "training/mobo_quick.yaml", "--out", "{tmp}/mobo"]
_FIT = ["rl", "rule", "fit", "--track", "oval", "--w", "0.5", "-o", "{tmp}/r.json"]

_ENV = ["catalog", "envelope", "--track", "oval", "--out", "{tmp}/env"]

CASES = [
    # --- plant perturbations and controller assumptions (docs/envelope.md)
    (_LAP + ["--perturb", "{pert_neg.yaml}"], "perturbation: delay_s.accel=-0.1"),
    (_LAP + ["--perturb", "{pert_nan.yaml}"], "noise.pos_m=nan"),
    (_LAP + ["--perturb", "{pert_mu0.yaml}"], "mu_f_scale=0"),
    (_LAP + ["--perturb", "{pert_key.yaml}"], "unknown key(s) ['delay']"),
    (_LAP + ["--perturb", "{tmp}/no_such.yaml"], "--perturb"),
    (_LAP + ["--model-delay", "-1"], "--model-delay -1: must be"),
    (_LAP + ["--model-mu-scale", "0"], "--model-mu-scale 0: must be"),
    (_CERT + ["--perturb", "{pert_neg.yaml}"], "delay_s.accel=-0.1"),
    (_ENV + ["--check", "{pert_nan.yaml}"], "noise.pos_m=nan"),
    (_ENV + ["--duration", "-1"], "--duration -1: must be"),
    (_ENV + ["--starts", "0"], "--starts 0: must be"),
    (_ENV + ["--model-delay", "nan"], "--model-delay nan: must be"),
    (_EXP + ["--model-delay", "-0.1"], "--model-delay -0.1: must be"),
    (_EXP + ["--model-mu-scale", "0"], "--model-mu-scale 0: must be"),
    (["catalog", "assume", CAT, "--model-delay", "9", "-o", "{tmp}/a.json"], "--model-delay 9: must be"),
    # --- wmpc lap: numbers
    (_LAP + ["--duration", "-5"], "--duration -5: must be a finite number of seconds >= 0.02"),
    (_LAP + ["--duration", "0"], "--duration 0: must be"),
    (_LAP + ["--duration", "nan"], "--duration nan: must be"),
    (_LAP + ["--duration", "inf"], "--duration inf: must be"),
    (_LAP + ["--duration", "1e9"], "--duration 1e9: must be a finite number of seconds >= 0.02 and <= 36000"),
    (_LAP + ["--duration", "ten"], "--duration ten: not a number"),
    (_LAP + ["--duration", ""], "--duration : not a number"),
    (_LAP + ["--start-index", "-1"], "--start-index -1: must be an integer >= 0"),
    (_LAP + ["--start-index", "1.5"], "--start-index 1.5: not an integer"),
    (_LAP + ["--start-index", "999999"], "--start-index 999999: out of range for track oval"),
    (_LAP + ["--max-lat-dev", "0"], "--max-lat-dev 0: must be a finite number of metres > 0"),
    (_LAP + ["--max-lat-dev=-inf"], "--max-lat-dev -inf: must be"),
    (_LAP + ["--usage-lat", "1.5"], "--usage-lat 1.5: must be a finite number > 0 and <= 1"),
    (_LAP + ["--usage-lat", "0"], "--usage-lat 0: must be"),
    (_LAP + ["--usage-lon", "nan"], "--usage-lon nan: must be"),
    (_LAP + ["--usage-lon", "-0.5"], "--usage-lon -0.5: must be"),
    (_LAP + ["--theta", "1,2,3"], "--theta '1,2,3': expected 7 values"),
    (_LAP + ["--theta", "5,1,15,4,300,1000,nan"], "nan"),
    (_LAP + ["--theta", "a,b,c,d,e,f,g"], "theta"),
    (_LAP + ["--theta", "5,1,15,4,300,1000,1e12"], "L2"),
    (_LAP + ["--solver", "ipopt"], "--solver invalid choice: 'ipopt'"),
    (_LAP + ["--profile", "fast"], "--profile invalid choice: 'fast'"),
    (_LAP + ["--plant", "real"], "--plant invalid choice: 'real'"),
    (_LAP + ["--theta", "5,1,15,4,300,1000,1000", "--catalog", CAT], "not allowed with argument"),
    (_LAP + ["--set", "3"], "--set needs --catalog"),
    (_LAP + ["--catalog", CAT, "--set", "99"], "--set 99: "),
    (_LAP + ["--catalog", CAT, "--set", "-1"], "--set -1: must be an integer >= 0"),
    (_LAP + ["--catalog", "{cat_default_float.json}"], "default = 2.7: must be an integer set index"),
    (_LAP + ["--catalog", "{cat_default_str.json}"], "default = 'abc': must be an integer"),
    (_LAP + ["--catalog", "{cat_default_big.json}"], "default set 99 must be an integer in [0, 21]"),
    (_LAP + ["--catalog", "{cat_default_bool.json}"], "default = True: must be an integer"),
    (_LAP + ["--catalog", "{cat_sets_str.json}"], "sets = 'all of them': must be a non-empty list"),
    (_LAP + ["--catalog", "{cat_sets_empty.json}"], "sets = '[]': must be a non-empty list"),
    (_LAP + ["--catalog", "{cat_theta_str.json}"], "sets[0].theta = ['a'"),
    (_LAP + ["--catalog", "{cat_theta_short.json}"], "sets[0].theta = [1, 2, 3]: must be 7 numbers"),
    (_LAP + ["--catalog", "{cat_theta_oob.json}"], "set 0: "),
    (_LAP + ["--catalog", "{cat_certified_str.json}"], "sets[0].certified = 'yes': must be true, false or null"),
    (_LAP + ["--catalog", "{cat_edited.json}"], "content_hash"),
    (_LAP + ["--catalog", "{cat_list.json}"], "missing field 'sets'"),
    (_LAP + ["--catalog", "{cat_broken.json}"], "not valid JSON"),
    (_LAP + ["--catalog", "{cat_empty.json}"], "not valid JSON"),
    (_LAP + ["--catalog", "{cat_6col.csv}"], "expected 7 columns"),
    (_LAP + ["--catalog", "{cat_nan.csv}"], "set 0: "),
    (_LAP + ["--catalog", "{cat_words.csv}"], "could not convert"),
    (_LAP + ["--catalog", "missing.json"], "--catalog missing.json: no such catalog"),
    (_LAP + ["--catalog", "{empty_dir}"], "is a folder, not a catalog"),
    (_LAP + ["--catalog", "{random.pt}"], "not a catalog: valid extensions .json, .csv"),
    (_LAP[:3] + ["--out", F], "is a file; give a folder to write into"),
    (_LAP[:3] + ["--out", NF], "is a file, not a folder"),
    (["lap", "--track", "no_such_track_xyz"], "--track 'no_such_track_xyz': cannot load it"),
    (["lap", "--track", "{track_bad.csv}"], "track_bad.csv"),
    (["lap", "--track", "{empty_dir}"], "--track"),
    (_LAP + ["--plant-fmu", "{random.fmu}"], "--plant-fmu and --plant-map go together"),
    (_LAP + ["--plant-fmu", "missing.fmu", "--plant-map", "{map_bad.yaml}"], "--plant-fmu missing.fmu: no such FMU"),
    (_LAP + ["--plant-map", "{random.pt}"], "not a mapping: valid extensions .yaml, .yml"),
    (["lap"], "the following arguments are required: --track"),
    (["lap", "--track", "oval", "--durration", "5"], "unrecognized arguments: --durration 5"),
    # --- wmpc track
    (["track", "info", "no_such_track_xyz"], "track 'no_such_track_xyz': cannot load it"),
    (["track", "info", "{track_bad.csv}"], "track_bad.csv"),
    (["track", "info", "{cat_empty.json}"], "cat_empty.json"),
    (["track", "plot", "oval", "-o", "{tmp}/t.xyz"], "unknown extension '.xyz'; valid: "),
    (["track", "plot", "oval", "-o", "{tmp}/t"], "unknown extension '(none)'"),
    (["track", "plot", "oval", "-o", "{empty_dir}"], "is a folder; give the image to write"),
    (["track", "plot", "oval", "-o", NF + ".png"], "is a file, not a folder"),
    (["track", "plot", "no_such_track_xyz", "-o", "{tmp}/t.png"], "cannot load it"),
    (["track", "show", "oval"], "invalid choice: 'show'"),
    # --- wmpc fmu
    (_FMU + ["--substeps", "100000000"], "--substeps 100000000: too large (it would take about 880 GB of generated C"),
    (_FMU + ["--substeps", "0"], "--substeps 0: must be an integer >= 1"),
    (_FMU + ["--substeps", "-4"], "--substeps -4: must be an integer >= 1"),
    (_FMU + ["--substeps", "4.5"], "--substeps 4.5: not an integer"),
    (_FMU + ["--dt", "0"], "--dt 0: must be a finite number of seconds > 0 and <= 1"),
    (_FMU + ["--dt", "nan"], "--dt nan: must be"),
    (_FMU + ["--dt", "10"], "--dt 10: must be"),
    (_FMU + ["--name", "my plant"], "model_name must be a C identifier"),
    (_FMU + ["--name", "A", "--variant", "si", "kmh_deg"], "--name needs a single --variant"),
    (_FMU + ["--variant", "mph"], "unknown FMU variant 'mph'"),
    (_FMU + ["--variant", "{scn_typo.yaml}"], "unknown key"),
    (_FMU + ["--vehicle", "{veh_syntax.yaml}"], "veh_syntax.yaml: the vehicle file is not valid YAML"),
    (_FMU + ["--vehicle", "{veh_string.yaml}"], "veh_string.yaml: chassis.m = 'heavy': must be a number"),
    (_FMU + ["--vehicle", "{veh_negative.yaml}"], "veh_negative.yaml: chassis: vehicle parameters must be finite"),
    (_FMU + ["--vehicle", "{veh_empty.yaml}"], "veh_empty.yaml: expected a mapping at top level"),
    (_FMU + ["--vehicle", "{veh_list.yaml}"], "veh_list.yaml: expected a mapping at top level, got list"),
    (_FMU + ["--vehicle", "{veh_unknown.yaml}"], "unknown top-level key(s) ['wings']"),
    (_FMU + ["--vehicle", "missing.yaml"], "--vehicle missing.yaml: no such vehicle YAML"),
    (["fmu", "build", "-o", F], "is a file; give a folder to write into"),
    (["fmu", "check", "{random.fmu}"], "not a readable FMU"),
    (["fmu", "check", "missing.fmu"], "no such FMU"),
    (["fmu", "check", "{random.fmu}", "--plant-map", "missing.yaml"], "--plant-map missing.yaml: no such mapping"),
    # --- wmpc export controller
    (_EXP + ["--demo-seconds", "0"], "--demo-seconds 0: must be"),
    (_EXP + ["--demo-seconds", "1e6"], "--demo-seconds 1e6: must be a finite number of seconds > 0 and <= 600"),
    (_EXP + ["--target", "sparc"], "--target 'sparc': unknown"),
    (["export", "controller", "--catalog", "{cat_uncertified.json}", "-o", "{tmp}/p"],
     "1 of 1 sets not certified (set 0: never certified)"),
    (["export", "controller", "--catalog", "{cat_forged.json}", "-o", "{tmp}/p"],
     "set 0: certified: True but no certified_hash"),
    (["export", "controller", "--catalog", "{cat_edited_nohash.json}", "-o", "{tmp}/p"],
     "set 3: certified: True for θ"),
    (["export", "controller", "--catalog", "{cat_6col.csv}", "-o", "{tmp}/p"], "expected 7 columns"),
    (["export", "controller", "--catalog", "{cat_nan.csv}", "-o", "{tmp}/p"], "set 0:"),
    (["export", "controller", "--catalog", "missing.json", "-o", "{tmp}/p"], "cannot read catalog"),
    (["export", "controller", "--catalog", CAT, "-o", F], "is a file; give a folder"),
    (["export", "controller", "--catalog", CAT, "-o", NF], "is a file, not a folder"),
    (_EXP + ["--track", "no_such_track_xyz"], "--track 'no_such_track_xyz': cannot load it"),
    (["export", "controller", "-o", "{tmp}/p"], "the following arguments are required: --catalog"),
    # --- wmpc export policy / policy-fmu / controller-fmu, wmpc verify
    (["export", "policy", "--policy", "missing.onnx", "-o", "{tmp}/pp"], "--policy missing.onnx: no such policy"),
    (["export", "policy", "--policy", "{random.zip}", "-o", "{tmp}/pp"], "not a policy: valid extensions .onnx"),
    (["export", "policy", "--policy", "{random.onnx}", "-o", "{tmp}/pp"], "random.onnx"),
    (["export", "policy", "--policy", "{unhashed.onnx}", "-o", "{tmp}/pp"], "catalog_hash"),
    (["export", "policy", "-o", F], "is a file; give a folder"),
    (["export", "policy", "-o", "{tmp}/pp", "--track", "no_such_track_xyz"], "cannot load it"),
    (["export", "policy", "-o", "{tmp}/pp", "--catalog", "{cat_default_str.json}"], "default = 'abc'"),
    (["export", "policy-fmu", "--policy", "missing.onnx", "-o", "{tmp}/pf"], "no such policy"),
    (["export", "policy-fmu", "-o", NF], "is a file, not a folder"),
    (["export", "policy-fmu", "-o", "{tmp}/pf", "--track", "no_such_track_xyz"], "cannot load it"),
    (["export", "controller-fmu", "--catalog", "{cat_uncertified.json}", "-o", "{tmp}/cf"], "not certified"),
    (["export", "controller-fmu", "--catalog", "missing.json", "-o", "{tmp}/cf"], "no such catalog"),
    (["export", "controller-fmu", "-o", "{tmp}/cf", "--track", "no_such_track_xyz"], "cannot load it"),
    (["verify", "--catalog", "missing.json"], "--catalog missing.json: no such catalog"),
    (["verify", "--policy", "missing.onnx"], "--policy missing.onnx: no such policy"),
    (["verify", "--recheck", "-1"], "--recheck -1: must be an integer >= 0"),
    (["verify", "--recheck", "1000000"], "--recheck 1000000: too large"),
    (["pipeline", "run", "missing.yaml"], "file missing.yaml: no such pipeline file"),
    (["pipeline", "run", "{random.pt}"], "not a pipeline file: valid extensions .yaml, .yml"),
    (["pipeline", "verify", "missing.yaml"], "no such pipeline file"),
    (["pipeline", "run", "{pipe_veh_string.yaml}"], "vehicle: " + "{veh_string.yaml}: chassis.m = 'heavy': must be a number"),
    (["pipeline", "run", "{pipe_veh_negative.yaml}"], "veh_negative.yaml: chassis: vehicle parameters must be finite"),
    (["pipeline", "run", "{pipe_veh_syntax.yaml}"], "veh_syntax.yaml: the vehicle file is not valid YAML"),
    (["pipeline", "run", "{pipe_veh_unknown.yaml}"], "unknown top-level key(s) ['wings']"),
    (["pipeline", "run", "{pipe_veh_missing.yaml}"], "vehicle = 'no_such_car.yaml': no such vehicle file"),
    (["pipeline", "run", "{pipe_veh_number.yaml}"], "vehicle = 5: must be the path of a vehicle file"),
    (["pipeline", "verify", "{pipe_veh_string.yaml}"], "chassis.m = 'heavy': must be a number"),
    (["pipeline", "verify", "{scn_ok.yaml}", "--recheck", "-3"], "--recheck -3: must be an integer >= 0"),
    (_EVAL + ["--starts", "0"], "--starts 0: must be an integer >= 1"),
    (_EVAL + ["--starts", "100000"], "--starts 100000: too large"),
    (_CERT + ["--executor", "slurm"], "invalid choice: 'slurm'"),
    (_SIL + ["{scn_ok.yaml}", "--backend", "c"], "--backend invalid choice: 'c'"),
    (["export", "controller-fmu", "-o", "{tmp}/f", "--target", "sparc"], "--target 'sparc': unknown"),
    (["export", "controller-fmu", "-o", F], "is a file; give a folder"),
    (["export", "loop-ssp", "-o", "{tmp}/loop.txt"], ".ssp"),
    (["export", "loop-ssp", "-o", "{tmp}/loop.ssp", "--track", "no_such_track_xyz"],
     "--track 'no_such_track_xyz': cannot load it"),
    (["export", "loop-ssp", "-o", "{tmp}/loop.ssp", "--start-index", "999999"], "out of range"),
    (["export", "loop-ssp", "--ssp-version", "3", "-o", "{tmp}/loop.ssp"], "--ssp-version invalid choice: 3"),
    (["export", "loop-ssp", "--ssp-version", "2", "-o", "{tmp}/loop.ssp", "--run", "5"], "--run needs --container"),
    (["export", "loop-ssp", "--ssp-version", "2", "-o", "{tmp}/loop.ssp", "--container", "{tmp}/c.fmu", "--run", "nan"],
     "--run nan: must be a finite number"),
    (["export", "loop-ssp", "--ssp-version", "2", "-o", "{tmp}/loop.ssp", "--container", "{tmp}/c.txt"], ".fmu"),
    (["export", "loop-ssp", "--ssp-version", "2", "-o", "{tmp}/loop.ssp", "--scenario", "missing.yaml"],
     "no such scenario"),
    (["export", "loop-ssp", "-o", "{tmp}/loop.ssp", "--container", "{tmp}/c.fmu"], "options of --ssp-version 2"),
    (["export", "bus-fmu", "-o", "{tmp}/bus", "--ports", "Plant,Plant"], "need >= 2 distinct identifiers"),
    (["export", "bus-fmu", "-o", "{tmp}/bus", "--ports", "Plant"], "need >= 2 distinct identifiers"),
    (["export", "bus-fmu", "-o", F], "is a file"),
    # --- wmpc sil
    (_SIL + ["{scn_empty.yaml}"], "criteria: None: a scenario without pass criteria always passes"),
    (_SIL + ["{scn_nocrit.yaml}"], "say 'criteria: none'"),
    (_SIL + ["{scn_crit_empty.yaml}"], "always passes"),
    (_SIL + ["{scn_leaf_crc.yaml}"], "valid under 'rejected': counter, crc, hash, length, range"),
    (_SIL + ["{scn_leaf_bus.yaml}"], "unknown metric 'bus.load.totl'; valid under 'bus.load'"),
    (_SIL + ["{scn_leaf_plant.yaml}"], "unknown metric 'plant.no_such_counter'"),
    (_SIL + ["{scn_group.yaml}"], "'bus.load' is a group, not a value"),
    (_SIL + ["{scn_root.yaml}"], "unknown metric 'max_lateral'; valid metrics:"),
    (_SIL + ["{scn_op.yaml}"], "unknown comparison 'below'"),
    (_SIL + ["{scn_nan.yaml}"], "max: nan must be a finite number"),
    (_SIL + ["{scn_seed.yaml}"], "seed=-1 must be an integer in 0..2**32-1"),
    (_SIL + ["{scn_rate.yaml}"], "rate=1.5 must be in [0, 1]"),
    (_SIL + ["{scn_msgs.yaml}"], "messages=5 must be a message name"),
    (_SIL + ["{scn_msg_name.yaml}"], "messages ['VehMotoin'] not in the DBC"),
    (_SIL + ["{scn_fault_type.yaml}"], "'explode' is not a fault type"),
    (_SIL + ["{scn_long.yaml}"], "duration: 1000000000.0 is too long a run; valid: up to 36000"),
    (_SIL + ["{scn_laps.yaml}"], "laps: 1000000.0 is too long a run"),
    (_SIL + ["{scn_dur_str.yaml}"], "duration: 'ten' must be a finite number > 0"),
    (_SIL + ["{scn_track.yaml}"], "track 'no_such_track_xyz'"),
    (_SIL + ["{scn_start.yaml}"], "start_index 999999: out of range for track oval"),
    (_SIL + ["{scn_policy.yaml}"], "policy 'bogus' is not a policy; valid: auto, shipped"),
    (_SIL + ["{scn_policy_missing.yaml}"], "missing.onnx: no such ONNX policy"),
    (_SIL + ["{scn_policy_random.yaml}"], "onnxruntime cannot load it"),
    (_SIL + ["{scn_policy_unhashed.yaml}"], "carries no catalog hash"),
    (_SIL + ["{scn_policy_const.yaml}"], "expected constant:K with an integer K"),
    (_SIL + ["{scn_typo.yaml}"], "unknown keys ['duraton']"),
    (_SIL + ["{scn_list.yaml}"], "a scenario is a mapping at the top level, got list"),
    (_SIL + ["{scn_syntax.yaml}"], "the scenario is not valid YAML"),
    (_SIL + ["{scn_usage.yaml}"], "track_options="),
    (_SIL + ["{scn_ctrl.yaml}"], "stale_max_s=inf must be a number > 0"),
    (_SIL + ["{scn_bus.yaml}"], "interface='nonsense'"),
    (_SIL + ["{scn_logs.yaml}"], "logs ['mp4']"),
    (_SIL + ["missing.yaml"], "--scenario missing.yaml: no such scenario"),
    (_SIL + ["{random.pt}"], "not a scenario: valid extensions .yaml, .yml"),
    (_SIL + ["{scn_ok.yaml}", "--duration", "-1"], "--duration -1: must be"),
    (_SIL + ["{scn_ok.yaml}", "--duration", "1e12"], "--duration 1e12: must be"),
    (_SIL + ["{scn_ok.yaml}", "--policy", "constant:-1"], "constant:K with an integer K >= 0"),
    (_SIL + ["{scn_ok.yaml}", "--fmu", "missing.fmu"], "--fmu missing.fmu: no such FMU"),
    (["sil", "run", "--scenario", "{scn_seed.yaml}", "--out", F], "is a file; give a folder"),
    (["sil", "run", "--scenario", "{scn_policy_unhashed.yaml}", "--out", "{tmp}/s", "--catalog", "{cat_6col.csv}"],
     "expected 7 columns"),
    (["sil", "run", "--scenario", "{scn_policy_unhashed.yaml}", "--out", "{tmp}/s", "--catalog", "{cat_forged.json}"],
     "OnnxPolicy(unhashed.onnx): the policy has 22 actions"),
    (["sil", "run", "--scenario", "{scn_policy_const.yaml}".replace("const", "const"), "--out", "{tmp}/s",
      "--policy", "default", "--catalog", "{cat_6col.csv}"], "expected 7 columns"),
    (["sil", "run", "--scenario", "{scn_ok.yaml}", "--out", "{tmp}/s", "--policy", "default",
      "--controller", "{empty_dir}"], "not a controller package (no manifest.json)"),
    (["sil", "test", "{tmp}/no_such_folder", "--out", "{tmp}/t"], "no such scenario folder"),
    (_SIL + ["{scn_ok.yaml}", "--catalog", CAT, "--controller", "{empty_dir}"], "give one of them"),
    (_SIL + ["{scn_ok.yaml}", "--fmu", "{random.fmu}"], "--fmu {random.fmu}: not a readable FMU"),
    (["sil", "test", "{scn_dir}", "--out", "{tmp}/t", "--fmu", "{random.fmu}"], "not a readable FMU"),
    (["sil", "test", "{empty_dir}", "--out", "{tmp}/t"], "no *.yaml scenario files"),
    (["sil", "test", "{scn_dir}", "--out", "{tmp}/t", "--junit", "{tmp}/j.txt"], "unknown extension '.txt'"),
    (["sil", "test", "{scn_dir}", "--out", "{tmp}/t", "--policy", "{unhashed.onnx}"], "carries no catalog hash"),
    (["sil", "test", "{scn_dir}", "--out", F], "is a file; give a folder"),
    (["sil", "test", "{scn_bad_dir}", "--out", "{tmp}/t"], "2 of 3 scenarios invalid"),
    (["sil", "test", "{scn_bad_dir}", "--out", "{tmp}/t"], "seed=-1 must be an integer in 0..2**32-1"),
    (["sil", "test", "{scn_dir}", "--out", "{tmp}/t", "--duration", "0"], "--duration 0: must be"),
    (["sil", "replay", "{random.blf}"], "random.blf: "),
    (["sil", "replay", "{random2.blf}"], "random2.blf: "),
    (["sil", "replay", "{random.asc}"], "no CAN frames in this log"),
    (["sil", "replay", "missing.blf"], "no such CAN log"),
    (["sil", "replay", "{random.pt}"], "not a CAN log: valid extensions .blf, .asc"),
    (["sil", "replay", "{random.blf}", "--out", "{tmp}/r.docx"], "unknown extension '.docx'"),
    (["sil", "dbc", "--dbc", "missing.dbc"], "no such DBC file"),
    # --- hostile files found by a sweep outside the table
    (_SIL + ["{scn_name.yaml}"], "name: '../../evil' must be a plain file name"),
    (_SIL + ["{scn_socketcan.yaml}"], "cannot open bus socketcan:nonexist0"),
    (_SIL + ["{scn_equals.yaml}"], "equals: [1] must be a single value"),
    (_SIL + ["{scn_short.yaml}"], "duration: 0.001 is shorter than one 0.02 s cycle"),
    (_SIL + ["{scn_const_big.yaml}"], "policy 'constant:999': K must be in 0..21"),
    (["rl", "train", "--config", "{rl_envs.yaml}"], "n_envs=100000 is too large; valid: 1..256"),
    (["rl", "train", "--config", "{rl_steps.yaml}"], "total_timesteps=1000000000000000 is too large"),
    (["rl", "train", "--config", "{rl_seed.yaml}"], "seed=-1 must be an integer in 0..2**32-1"),
    (["rl", "train", "--config", "{rl_name.yaml}"], "name: '../evil' must be a plain file name"),
    (["mobo", "run", "--config", "{mobo_budget.yaml}"], "evaluations is too many; valid: up to 10**6"),
    (["mobo", "run", "--config", "{mobo_seed.yaml}"], "seed=-1 must be a non-negative integer"),
    (["mobo", "run", "--config", "{mobo_name.yaml}"], "name='../../evil' must be a plain file name"),
    (["mobo", "run", "--config", "{mobo_track.yaml}", "--out", "{tmp}/m"], "tracks 'no_such_track_xyz': cannot load"),
    (_FMU + ["--variant", "{variant_name.yaml}"], "model_name=5 must be a C identifier"),
    (["catalog", "show", "{cat_prov_usage.json}"], "provenance.certification.track_options"),
    (["catalog", "show", "{cat_prov_certs.json}"], "provenance.certifications = x: must be a list"),
    # --- files that are not text, or nested to exhaust the parser
    (_SIL + ["{bin.yaml}"], "cannot read the scenario: 'utf-8' codec can't decode"),
    (_SIL + ["{deep.yaml}"], "the scenario is nested too deeply"),
    (_LAP + ["--catalog", "{bin.json}"], "cannot read catalog: 'utf-8' codec"),
    (_LAP + ["--catalog", "{bin.csv}"], "cannot read catalog"),
    (_LAP + ["--catalog", "{deep.json}"], "nested too deeply to be a catalog"),
    (_FMU + ["--vehicle", "{bin_vehicle.yaml}"], "cannot read vehicle file"),
    (["lap", "--track", "{bin_track.csv}"], "bin_track.csv"),
    (["lap", "--track", "{deep_track.json}"], "nested too deeply to be a track file"),
    (_LAP + ["--plant-fmu", "{random.fmu}", "--plant-map", "{bin_map.yaml}"], "bin_map.yaml"),
    (["mobo", "run", "--config", "{bin_config.yaml}"], "cannot read the"),
    (["rl", "train", "--config", "{bin_config.yaml}"], "cannot read the"),
    (_LAP + ["--duration", "1e-300"], "--duration 1e-300: must be a finite number of seconds >= 0.02"),
    (["track", "plot", "oval", "-o", "/proc/wmpc_x.png"], "cannot write into /proc"),
    (_LAP[:3] + ["--out", "/proc/wmpc_lap"], "cannot write into /proc"),
    # --- wmpc catalog
    (["catalog", "show", "{cat_default_float.json}"], "default = 2.7: must be an integer"),
    (["catalog", "show", "{cat_default_str.json}"], "default = 'abc'"),
    (["catalog", "show", "missing.json"], "no such catalog"),
    (["catalog", "show", "{cat_broken.json}"], "not valid JSON"),
    (["catalog", "reduce", "{empty_run}", "-o", "{tmp}/c.json"], "no MOBO run here (no trials.jsonl)"),
    (["catalog", "reduce", "{empty_run}", "-o", "{tmp}/c.json", "--seed", "-1"], "--seed -1: must be an integer >= 0"),
    (["catalog", "reduce", "{empty_run}", "-o", "{tmp}/c.json", "--seed", "99999999999"], "--seed 99999999999: too large"),
    (["catalog", "reduce", "{empty_run}", "-o", "{tmp}/c.json", "--per-group", "0"], "--per-group 0: must be"),
    (["catalog", "reduce", "{empty_run}", "-o", "{tmp}/c.txt"], "unknown extension '.txt'"),
    (["catalog", "reduce", "{empty_run}", "-o", "{empty_dir}"], "is a folder; give the catalog to write"),
    (_CERT + ["--duration", "inf"], "--duration inf: must be"),
    (_CERT + ["--usage-lat", "2"], "--usage-lat 2: must be"),
    (_CERT + ["--starts", "0"], "--starts 0: must be an integer >= 1"),
    (_CERT + ["--starts", "100000"], "--starts 100000: too large"),
    (_CERT + ["--workers", "0"], "--workers 0: must be an integer >= 1"),
    (_CERT + ["--workers", "100000"], "--workers 100000: too large"),
    (_CERT + ["--run-in", "-1"], "--run-in -1: must be"),
    (_CERT + ["--run-in", "60"], "--run-in 60: must be"),
    (_CERT + ["--profile", "fast"], "invalid choice: 'fast'"),
    (_CERT + ["--report", "{empty_dir}"], "is a folder"),
    (["catalog", "certify", CAT, "--track", "no_such_track_xyz", "-o", "{tmp}/c.json"], "cannot load it"),
    (["catalog", "certify", "{cat_default_str.json}", "--track", "oval", "-o", "{tmp}/c.json"], "default = 'abc'"),
    (["catalog", "certify", CAT, "-o", "{tmp}/c.json"], "the following arguments are required: --track"),
    (_CMP + ["--ref-point", "nan", "nan"], "--ref-point nan: must be a finite number > 0"),
    (_CMP + ["--ref-point", "1", "-1"], "--ref-point -1: must be"),
    (_CMP + ["--ref-point", "1"], "--ref-point expected 2 arguments"),
    (_CMP + ["--duration", "nan"], "--duration nan"),
    (_CMP + ["--usage-lon", "0"], "--usage-lon 0: must be"),
    (_CMP + ["--json", "{tmp}/x.csv"], "unknown extension '.csv'"),
    (["catalog", "compare", "missing.json", "--track", "oval"], "cannot read catalog"),
    (["catalog", "compare", CAT, "a=" + CAT, "a=" + CAT, "--track", "oval"], "is given twice"),
    (["catalog", "compare", CAT, "--track", "no_such_track_xyz"], "cannot load it"),
    # --- wmpc mobo
    (_MOBO + ["--resume"], "--resume: {tmp}/mobo holds no run to resume"),
    (["mobo", "run", "--config", "training/mobo_quick.yaml", "--out", "{empty_run}", "--resume"], "holds no run"),
    (_MOBO + ["--workers", "0"], "--workers 0: must be"),
    (_MOBO + ["--workers", "-2"], "--workers -2: must be"),
    (_MOBO + ["--executor", "slurm"], "invalid choice: 'slurm'"),
    (_MOBO + ["--strategy", "random"], "invalid choice: 'random'"),
    (["mobo", "run", "--config", "missing.yaml"], "--config missing.yaml: no such configuration"),
    (["mobo", "run", "--config", "{mobo_bad.yaml}", "--out", "{tmp}/m"], "budgett"),
    (["mobo", "run", "--config", "{scn_syntax.yaml}", "--out", "{tmp}/m"], "not valid YAML"),
    (["mobo", "run", "--config", "{random.pt}"], "not a configuration: valid extensions"),
    (["mobo", "run", "--config", "training/mobo_quick.yaml", "--out", F], "is a file; give a folder"),
    (["mobo", "plot", "{empty_run}", "-o", "{tmp}/p"], "no MOBO run here (no trials.jsonl)"),
    (["mobo", "versus", "{empty_run}", "{empty_run}", "--config", "training/mobo_quick.yaml"], "no MOBO run here"),
    (["mobo", "recheck", "{empty_run}", "--config", "training/mobo_quick.yaml"], "no MOBO run here"),
    (["mobo", "recheck", "runs/mobo_paper_r2", "--config", "training/mobo_quick.yaml", "-n", "0"], "-n 0: must be"),
    (["mobo", "recheck", "runs/mobo_paper_r2", "--config", "training/mobo_quick.yaml", "--tolerance", "nan"],
     "--tolerance nan: must be"),
    # --- wmpc rl
    (["rl", "train", "--config", "{rl_badtrack.yaml}", "--out", "{tmp}/rl"], "cannot load track 'no_such_track_xyz'"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--out", "{tmp}/rl", "--tracks", "no_such_track_xyz"],
     "cannot load track 'no_such_track_xyz'"),
    (["rl", "train", "--config", "{rl_unknown_key.yaml}", "--out", "{tmp}/rl"], "n_envz"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--out", "{tmp}/rl", "--resume"], "--resume: no checkpoint"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--steps", "0"], "--steps 0: must be"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--steps", "1e12"], "--steps 1e12: not an integer"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--steps", "10000000000000"], "--steps 10000000000000: too large"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--n-envs", "0"], "--n-envs 0: must be"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--n-envs", "5000"], "--n-envs 5000: too large"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--out", "{tmp}/rl", "--catalog", "{cat_default_float.json}"],
     "default = 2.7"),
    (["rl", "train", "--config", "training/rl_quick.yaml", "--out", F], "is a file; give a folder"),
    (_FQI + ["--states", "1000000000000"], "--states 1000000000000: too large (it would take 1e+12 states"),
    (_FQI + ["--states", "1e12"], "--states 1e12: not an integer"),
    (_FQI + ["--states", "0"], "--states 0: must be"),
    (_FQI + ["--seed", "-1"], "--seed -1: must be an integer >= 0"),
    (_FQI + ["--explore", "1.5"], "--explore 1.5: must be"),
    (_FQI + ["--gamma", "1"], "--gamma 1: must be a finite number >= 0 and < 1"),
    (_FQI + ["--iterations", "0"], "--iterations 0: must be"),
    (_FQI + ["--loss", "huber"], "invalid choice: 'huber'"),
    (_FQI + ["--resume"], "--resume: no transitions.npz"),
    (_FQI + ["--tracks", "no_such_track_xyz"], "cannot load track 'no_such_track_xyz'"),
    (_FQI + ["--data", "{random.pt}"], "not a transitions file: valid extensions .npz"),
    (_FQI + ["--data", "{tiny.npz}"], "not a transitions file"),
    (_FQI + ["--catalog", "{cat_broken.json}"], "not valid JSON"),
    (_EVAL, "not a PPO policy saved by stable-baselines3"),
    (_EVAL[:3] + ["{random.pt}"] + _EVAL[4:], "not a Q policy of wmpc_fmi.rl.fqi"),
    (_EVAL[:3] + ["{random.onnx}"] + _EVAL[4:], "onnxruntime cannot load it"),
    (_EVAL[:3] + ["missing.zip"] + _EVAL[4:], "no such policy file"),
    (_EVAL[:3] + ["{cat_broken.json}"] + _EVAL[4:], "not a JSON rule file"),
    (_EVAL + ["--duration", "-5"], "--duration -5: must be"),
    (_EVAL + ["--start-index", "-2"], "--start-index -2: must be"),
    (_EVAL + ["--start-index", "999999"], "--start-index 999999: out of range for track oval"),
    (_EVAL + ["--seed", "-3"], "--seed -3: must be"),
    (_EVAL + ["--reported", "a=nan,nan"], "RMS_LAT and RMS_VEL must be finite numbers > 0"),
    (_EVAL + ["--reported", "a=1"], "expected NAME=RMS_LAT,RMS_VEL"),
    (["rl", "evaluate", "--policy", "{random.zip}", "--track", "no_such_track_xyz"], "cannot load it"),
    (["rl", "evaluate", "--policy", "a={random.zip}", "a={random.zip}", "--track", "oval"], "given twice"),
    (["rl", "export-onnx", "{random.zip}", "-o", "{tmp}/p.onnx"], "not a PPO policy saved by stable-baselines3"),
    (["rl", "export-onnx", "{random.pt}", "-o", "{tmp}/p.onnx"], "not a Q policy"),
    (["rl", "export-onnx", "missing.zip", "-o", "{tmp}/p.onnx"], "no such policy"),
    (["rl", "export-onnx", "{random.zip}", "-o", "{tmp}/p.pt"], "unknown extension '.pt'; valid: .onnx"),
    (["rl", "export-onnx", "{random.zip}", "-o", "{tmp}/p.onnx", "--opset", "11"], "--opset 11: must be an integer >= 17"),
    (["rl", "export-onnx", "{random.zip}", "-o", "{tmp}/p.onnx", "--catalog", "{cat_6col.csv}"], "expected 7 columns"),
    (["rl", "export-onnx", "{random.onnx}", "-o", "{tmp}/p.onnx"], "not a policy: valid extensions .zip, .pt"),
    (_FIT + ["--w", "1.5"], "--w 1.5: must be a finite number >= 0 and <= 1"),
    (_FIT + ["--w", "nan"], "--w nan: must be"),
    (_FIT + ["--lookahead", "-1"], "--lookahead -1: must be"),
    (_FIT + ["--duration", "0"], "--duration 0: must be"),
    (_FIT + ["--start-index", "999999"], "--start-index 999999: out of range"),
    (_FIT + ["--profile", "fast"], "fast"),
    (_FIT + ["--catalog", "{cat_default_str.json}"], "default = 'abc'"),
    (["rl", "rule", "fit", "--track", "no_such_track_xyz", "--w", "0.5", "-o", "{tmp}/r.json"], "cannot load it"),
    (["rl", "rule", "fit", "--track", "oval", "--w", "0.5", "-o", "{tmp}/r.yaml"], "unknown extension '.yaml'"),
    (["rl", "rule", "sweep", "--track", "oval", "--eval-track", "no_such_track_xyz"], "cannot load it"),
    (["rl", "rule", "sweep", "--track", "oval", "--eval-track", "oval", "--w", "0.2", "2"], "--w 2: must be"),
    (["rl", "bench", "--steps", "0"], "--steps 0: must be an integer >= 1"),
    (["rl", "bench", "--steps", "-5"], "--steps -5: must be"),
    (["rl", "bench", "--steps", "100000000000"], "--steps 100000000000: too large"),
    (["rl", "bench", "--tracks", "no_such_track_xyz"], "--tracks 'no_such_track_xyz': cannot load it"),
    (["rl", "bench", "--catalog", "missing.json"], "no such catalog"),
    (["rl", "dance"], "invalid choice: 'dance'"),
    (["nonsense"], "invalid choice: 'nonsense'"),
]


def _fill(arg: str, files, tmp) -> str:
    out = arg.replace("{tmp}", str(tmp))
    while "{" in out and "}" in out:
        a, b = out.index("{"), out.index("}")
        out = out[:a] + str(files / out[a + 1:b]) + out[b + 1:]
    return out


@pytest.fixture
def tripwires(monkeypatch):
    """Each expensive entry point raises if it is reached."""
    import importlib

    def trap(name):
        def _called(*a, **k):
            raise AssertionError(f"{name} ran before the inputs were checked")
        return _called

    for mod, attr in TRIPWIRES:
        monkeypatch.setattr(importlib.import_module(mod), attr, trap(f"{mod}.{attr}"))


def test_the_table_is_large_and_covers_every_command():
    assert len(CASES) >= 150
    commands = {tuple(a for a in argv[:3] if not a.startswith("-") and "{" not in a)[:2] for argv, _ in CASES}
    for cmd in (("lap",), ("track", "info"), ("track", "plot"), ("fmu", "build"), ("fmu", "check"),
                ("export", "controller"), ("sil", "run"), ("sil", "test"), ("sil", "replay"), ("sil", "dbc"),
                ("catalog", "show"), ("catalog", "reduce"), ("catalog", "certify"), ("catalog", "compare"),
                ("mobo", "run"), ("mobo", "plot"), ("mobo", "versus"), ("mobo", "recheck"), ("rl", "train"),
                ("rl", "fqi"), ("rl", "evaluate"), ("rl", "export-onnx"), ("rl", "rule"), ("rl", "bench"),
                ("export", "policy"), ("export", "policy-fmu"), ("export", "controller-fmu"), ("verify",),
                ("pipeline", "run"), ("pipeline", "verify")):
        assert any(c[:len(cmd)] == cmd for c in commands), cmd


@pytest.mark.parametrize("argv, needle", CASES, ids=[f"{i:03d}-{' '.join(a[:2])}" for i, (a, _) in enumerate(CASES)])
def test_bad_input_exits_2_with_one_line_and_no_work(argv, needle, files, tmp_path, capsys, tripwires, monkeypatch):
    monkeypatch.setenv("SMOKE_TEST", "1")
    from pathlib import Path

    monkeypatch.chdir(Path(__file__).resolve().parents[2])  # training/ configs by their README paths
    args = [_fill(a, files, tmp_path) for a in argv]
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2, (args, err)
    assert "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("wmpc") and ": error: " in last, err
    assert _fill(needle, files, tmp_path) in err, (needle, err)


# -- the valid inputs around them still work ------------------------------------------------------------------

VALID = [
    _LAP + ["--duration", "36000", "--start-index", "0", "--usage-lat", "1", "--usage-lon", "0.01"],
    _LAP + ["--catalog", CAT, "--set", "21", "--max-lat-dev", "0.5"],
    _LAP[:3] + ["--out", "{tmp}/a/b/c/new"],
    _FMU + ["--substeps", "100", "--dt", "1"],
    _FMU + ["--substeps", "1", "--dt", "1e-4", "--variant", "si", "kmh_deg"],
    ["track", "plot", "oval", "-o", "{tmp}/t.svg"],
    ["track", "plot", "oval", "-o", "{tmp}/sub/t.PDF"],
    ["catalog", "reduce", "runs/mobo_paper_r2", "-o", "{tmp}/c.json", "--seed", "0"],
    ["catalog", "reduce", "runs/mobo_paper_r2", "-o", "{tmp}/c.json", "--seed", "4294967295"],
    _CMP + ["--ref-point", "1", "1", "--workers", "256"],
    _CERT + ["--run-in", "0", "--starts", "1000", "--report", "{tmp}/r.json"],
    _FQI + ["--states", "1000000", "--seed", "0", "--gamma", "0", "--explore", "1"],
    _EVAL + ["--start-index", "0", "--seed", "4294967295"],
    ["rl", "bench", "--steps", "1"],
    ["rl", "export-onnx", "{random.zip}", "-o", "{tmp}/x/p.onnx", "--opset", "20", "--allow-unhashed-policy"],
    _FIT + ["--w", "0", "--lookahead", "10"],
    _SIL + ["{scn_ok.yaml}", "--duration", "0.02", "--allow-unhashed-policy", "--policy", "constant:0"],
    ["sil", "replay", "{random.blf}", "--out", "{tmp}/r.jpg"],
    _MOBO + ["--workers", "1"],
    _EXP + ["--allow-uncertified", "--demo-seconds", "600"],
]


@pytest.mark.parametrize("argv", VALID, ids=[" ".join(a[:2]) for a in VALID])
def test_valid_values_next_to_the_bad_ones_parse(argv, files, tmp_path, monkeypatch):
    from pathlib import Path

    from wmpc_fmi.cli import build_parser

    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    args = build_parser().parse_args([_fill(a, files, tmp_path) for a in argv])
    assert callable(args.func)


def test_valid_runs_around_the_bad_inputs(files, tmp_path, capsys, caplog):
    """Real runs of valid inputs next to the refused ones: an edited catalog still shows and drives (it is only
    not certified), an uncertified one exports with --allow-uncertified (saying so), plots take any extension
    matplotlib writes, a scenario with 'criteria: none' loads."""
    from wmpc_fmi.can.scenario import load_scenario

    edited = str(files / "cat_edited_nohash.json")
    assert main(["catalog", "show", edited]) == 0
    out = capsys.readouterr().out
    assert " 3  " in out and "None" in out
    assert main(["track", "plot", "oval", "-o", str(tmp_path / "sub" / "t.svg")]) == 0
    assert (tmp_path / "sub" / "t.svg").stat().st_size > 1000
    assert main(["export", "controller", "--catalog", str(files / "cat_uncertified.json"), "-o", str(tmp_path / "p"),
                 "--allow-uncertified"]) == 0
    assert (tmp_path / "p" / "manifest.json").is_file()
    assert "exported anyway (--allow-uncertified)" in caplog.text
    assert main(["sil", "dbc"]) == 0
    assert load_scenario(files / "scn_ok.yaml").criteria == ()


# -- the patterns of the issue, one test each -----------------------------------------------------------------

def test_rl_tracks_are_checked_in_the_parent_before_env_workers(monkeypatch, files):
    """An unknown track in an RL config: one ConfigError in this process, no SubprocVecEnv started."""
    import stable_baselines3.common.vec_env as vec_env

    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.rl.config import load_config
    from wmpc_fmi.rl.train import make_vec_env

    def never(*a, **k):
        raise AssertionError("env workers were started")

    monkeypatch.setattr(vec_env, "SubprocVecEnv", never)
    cfg = load_config(files / "rl_badtrack.yaml")
    with pytest.raises(ConfigError, match="env.tracks: cannot load track 'no_such_track_xyz'"):
        make_vec_env(cfg, None, n_envs=2)


def test_mobo_resume_needs_a_run(tmp_path):
    from pathlib import Path

    from wmpc_fmi.errors import ConfigError
    from wmpc_fmi.mobo.config import load_config
    from wmpc_fmi.mobo.run import run_mobo

    cfg = load_config(Path(__file__).resolve().parents[2] / "training" / "mobo_quick.yaml")
    for folder in (tmp_path / "missing", tmp_path):
        with pytest.raises(ConfigError, match="holds no run to resume"):
            run_mobo(cfg, folder, resume=True, progress=False)
    assert not (tmp_path / "missing").exists()  # refused before the folder is made


def test_upper_bounds_state_the_projected_cost(capsys):
    assert main(["fmu", "build", "--substeps", "100000000"]) == 2
    assert "about 880 GB of generated C to compile" in capsys.readouterr().err
    assert main(["rl", "fqi", "--states", "1000000000000", "--config", "x.yaml"]) == 2
    err = capsys.readouterr().err
    assert "1e+12 states x every catalog set x 80 closed-loop steps: about" in err and "days of NMPC" in err


def test_one_line_for_a_list_of_problems():
    from wmpc_fmi.cli import one_line

    assert one_line("f.yaml: invalid scenario:\n  a: 1\n  b: 2\n") == "f.yaml: invalid scenario: a: 1; b: 2"
