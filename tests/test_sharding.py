"""Many devices: 8 fake CPU devices and a two-process ``jax.distributed`` run agree with one device.

Runs that need other device counts happen in subprocesses (``XLA_FLAGS`` must be set before jax is
imported); they start together and the one-device references run here meanwhile, so the file costs
about as long as its slowest subprocess. Tolerances, not equality: a different device count sums the
batch in another order, and Adam's first steps (tiny second moments) and contact dynamics amplify
last-bit differences.
"""

import json
import os
import pathlib
import socket
import subprocess
import sys
import textwrap
import types

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax import checkpoint, config, evaluate, metrics_log, policy, sharding, train

REPO = pathlib.Path(__file__).resolve().parents[1]
SMOKE = ["train.fsdp_min_size=1024"]  # the smoke model's arrays are small; shard the 64x64 ones anyway

TRAIN_8 = """
import json, sys, numpy as np, jax
from ejax import config, train
out = sys.argv[1]
report = {"devices": jax.device_count()}
for name, mode in (("dp8", "replicated"), ("fsdp8", "fsdp")):
  cfg = config.apply_overrides(config.load("bimodal:smoke"), %r + ["train.stop_at_step=10",
                               "train.param_sharding=" + mode])
  _, state = train.train(cfg, f"{out}/{name}", progress=False)
  specs = [x.sharding.spec for x in jax.tree.leaves(state.params)]
  report[name] = {"sharded_leaves": sum(s != jax.sharding.PartitionSpec() for s in specs),
                  "leaves": len(specs)}
  np.savez(f"{out}/{name}.npz", *[np.asarray(x) for x in jax.tree.leaves(state)])
print(json.dumps(report))
""" % SMOKE

TRAIN_DISTRIBUTED = """
import json, sys, jax
from ejax import config, sharding, train
assert sharding.initialize_distributed()
cfg = config.apply_overrides(config.load("bimodal:smoke"), ["train.stop_at_step=10"])
_, state = train.train(cfg, sys.argv[1], progress=False)
print(json.dumps({"process": jax.process_index(), "processes": jax.process_count(),
                  "devices": jax.device_count(), "local": jax.local_device_count(),
                  "step": int(state.step)}))
"""

EVAL = """
import sys, numpy as np, jax
sys.path.insert(0, %r)
import test_sharding
mesh = test_sharding.sharding.make_mesh()
results = test_sharding.random_policy_eval(mesh)
np.savez(sys.argv[1], devices=jax.device_count(), **results)
""" % str(REPO / "tests")


def smoke(*overrides):
  return config.apply_overrides(config.load("bimodal:smoke"), SMOKE + list(overrides))


def spawn(code: str, *args, devices: int, **env) -> subprocess.Popen:
  flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}".strip()
  env = {**os.environ, "XLA_FLAGS": flags,
         "JAX_PLATFORMS": "cpu", **env}
  return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), *map(str, args)], cwd=REPO, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, timeout: float = 600) -> dict:
  out, err = proc.communicate(timeout=timeout)
  assert proc.returncode == 0, err[-3000:]
  reports = [line for line in out.splitlines() if line.startswith("{")]  # libraries print too (mjx)
  return json.loads(reports[-1]) if reports else {}


def free_port() -> int:
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


def restored(workdir, tr, step=10):
  """A checkpoint restored onto this process's (one-device) layout."""
  state, _ = checkpoint.restore(checkpoint.manager(workdir), train.init_state(tr, jax.random.key(9)), step)
  return state


def assert_close(a, b, atol=2e-3):
  chex.assert_trees_all_close(jax.device_get(a), jax.device_get(b), atol=atol, rtol=1e-3)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
  """8-device runs, a 2-process x 2-device run and the uninterrupted 1-device run, side by side."""
  tmp = tmp_path_factory.mktemp("sharding")
  eight = spawn(TRAIN_8, tmp, devices=8)
  port = free_port()
  dist = [spawn(TRAIN_DISTRIBUTED, tmp / "dist", devices=2, JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}",
                JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(i)) for i in range(2)]
  assert jax.device_count() == 1, "the reference runs need a one-device process"
  tr, straight = train.train(smoke(), tmp / "straight", progress=False)
  return {"tmp": tmp, "tr": tr, "straight": straight, "eight": finish(eight),
          "dist": [finish(p) for p in dist]}


def test_eight_devices_train_like_one(runs):
  tr, tmp = runs["tr"], runs["tmp"]
  assert runs["eight"]["devices"] == 8
  assert runs["eight"]["dp8"]["sharded_leaves"] == 0
  assert 0 < runs["eight"]["fsdp8"]["sharded_leaves"] < runs["eight"]["fsdp8"]["leaves"]
  one = restored(tmp / "straight", tr)
  for name in ("dp8", "fsdp8"):
    assert_close(restored(tmp / name, tr), one)
    rows8 = metrics_log.read_jsonl(tmp / name / "metrics.jsonl")
    rows1 = metrics_log.read_jsonl(tmp / "straight" / "metrics.jsonl")[:len(rows8)]
    assert [r["step"] for r in rows8] == [r["step"] for r in rows1]
    for r8, r1 in zip(rows8, rows1):
      np.testing.assert_allclose(r8.get("train/loss", 0), r1.get("train/loss", 0), rtol=1e-4)


def test_checkpoint_from_eight_devices_restores_on_one_and_continues(runs):
  tr, tmp = runs["tr"], runs["tmp"]
  for name in ("dp8", "fsdp8"):
    saved = list(np.load(tmp / f"{name}.npz").values())
    got = restored(tmp / name, tr)
    for x, y in zip(jax.tree.leaves(got), saved):
      np.testing.assert_array_equal(np.asarray(x), y)  # bit-exact, whatever layout wrote it
    assert {x.sharding for x in jax.tree.leaves(got)} == {sharding.replicated(tr.mesh)}
  _, resumed = train.train(smoke(), tmp / "dp8", resume=True, progress=False)
  assert int(resumed.step) == int(runs["straight"].step) == 20
  assert_close(resumed, runs["straight"])
  rows = metrics_log.read_jsonl(tmp / "dp8" / "metrics.jsonl")
  assert [r["step"] for r in rows if "train/loss" in r] == [5, 10, 15, 20]
  pol, params, _ = policy.load(tmp / "fsdp8")  # the policy loader too, with no target layout given
  assert jax.tree.structure(params) == jax.tree.structure(resumed.params) and pol.horizon == 4


def test_two_process_distributed_run_agrees_with_one_process(runs):
  tr, tmp = runs["tr"], runs["tmp"]
  assert sorted(r["process"] for r in runs["dist"]) == [0, 1]
  assert all(r["processes"] == 2 and r["devices"] == 4 and r["local"] == 2 and r["step"] == 10
             for r in runs["dist"])
  assert_close(restored(tmp / "dist", tr), restored(tmp / "straight", tr))
  rows = metrics_log.read_jsonl(tmp / "dist" / "metrics.jsonl")  # process 0 alone writes the log
  assert [r["step"] for r in rows if "train/loss" in r] == [5, 10]


def test_batch_must_split_over_the_devices():
  mesh = sharding.make_mesh()
  fake_mesh = types.SimpleNamespace(size=3)  # only the device count matters here
  sharding.check_divisible(64, mesh, "train.batch_size")
  with pytest.raises(config.ConfigError, match="train.batch_size=64 must be divisible by the device count 3"):
    sharding.check_divisible(64, fake_mesh, "train.batch_size")
  with pytest.raises(config.ConfigError, match="valid: replicated, fsdp"):
    sharding.param_sharding(np.zeros(4), mesh, "zero3", 0)
  padded, n = sharding.pad_to_multiple(np.arange(10.0).reshape(5, 2), fake_mesh)
  assert n == 5 and padded.shape == (6, 2) and (padded[5] == padded[4]).all()


def random_policy_eval(mesh, num_episodes=1024, max_steps=16):
  """PushT episodes under a random-weights energy policy; ``mesh=None``: today's unsharded jit."""
  # only model and data shapes are used: no dataset needed
  cfg = config.apply_overrides(config.load("pusht:smoke"), [f"eval.max_steps={max_steps}"])
  env = evaluate.make_env(cfg)
  pol, params = policy.untrained(cfg, env, jax.random.key(0))
  rollout = evaluate.make_rollout(env, evaluate.policy_act_fn(pol), pol.obs_vector, pol.obs_horizon,
                                  pol.n_action_steps, max_steps)
  init_Nx5, key = evaluate.initial_states(num_episodes), jax.random.key(1)
  if mesh is None:
    results, _ = jax.jit(rollout, compiler_options=env.compiler_options)(params, jnp.asarray(init_Nx5), key)
  else:
    init_Nx5, params = evaluate.place(init_Nx5, params, mesh)
    assert init_Nx5.sharding == sharding.batch_sharding(mesh)
    fn = jax.jit(rollout, out_shardings=sharding.replicated(mesh), compiler_options=env.compiler_options)
    results, _ = fn(params, init_Nx5, sharding.put(key, sharding.replicated(mesh)))
  return {k: np.asarray(v)[:num_episodes] for k, v in jax.device_get(results).items()}


def test_sharded_evaluation_of_1024_episodes_matches_unsharded(tmp_path):
  proc = spawn(EVAL, tmp_path / "eight.npz", devices=8)
  one = random_policy_eval(None)
  finish(proc)
  eight = dict(np.load(tmp_path / "eight.npz"))
  assert int(eight.pop("devices")) == 8
  assert set(eight) == set(one) and len(one["max_reward"]) == 1024
  np.testing.assert_array_equal(eight["length"], one["length"])
  np.testing.assert_array_equal(eight["success"], one["success"])
  # per episode: contact dynamics amplify last-bit differences (as a change of batch size alone does)
  np.testing.assert_allclose(eight["max_reward"], one["max_reward"], atol=3e-2)
  s8, s1 = evaluate.summarize(eight), evaluate.summarize(one)
  assert abs(s8["score"] - s1["score"]) < 1e-3 and s8["nonfinite"] == s1["nonfinite"] == 0
