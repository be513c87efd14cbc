"""The RL benchmarks: ONNX inference against SB3 and the environment's throughput, on tiny budgets."""

from wmpc_fmi.bench import rl_env as bench


def test_bench_inference_and_env(tmp_path):
    res = bench.inference_latency(n_calls=100, n_actions=5, net_arch=(16, 16))
    assert res["same_actions"] and res["onnxruntime_us"] > 0 and res["sb3_predict_us"] > 0
    env = bench.env_throughput(2, tracks=("oval",))
    assert env["env_steps"] == 2 and env["sim_steps"] == 160 and env["ms_per_env_step"] > 0
