"""ejax.sweep: seeds x variants in one graph equal separate runs; every group evaluated in one graph equals
each group evaluated alone, also in chunks on an env that bounds its batch; the tables' statistics; the
notebooks' size settings."""

import dataclasses
import math

import chex
import flax.struct
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import pytest

from ejax import config, evaluate, policy, sweep, train
from ejax.data import normalize
from ejax.model import policy_net
from envs.pusht import env as pusht_env


def _without_key_bias(params):
  def zero(path, x):
    return 0.0 * x if jax.tree_util.keystr(path).endswith("['key']['bias']") else x
  return jax.tree_util.tree_map_with_path(zero, params)


def test_seeds_and_alphas_in_one_graph_equal_separate_runs():
  """Model (alpha, seed) of the group is what ``train.make_run_steps`` computes with ``train.keys`` of that
  seed and that alpha (the data is the group's, as in ``train.train`` with ``seed`` unchanged)."""
  cfg = config.apply_overrides(config.load("bimodal:smoke"), ["train.num_steps=10"])
  seeds, alphas = (0, 1), (1.0, 1.7)
  tr = train.make_trainer(cfg)
  variants = [(a, s) for a in alphas for s in seeds]
  keys = [train.keys(config.apply_overrides(cfg, [f"seed={s}"])) for _, s in variants]
  keys_K = {p: jnp.stack([k[p] for k in keys]) for p in ("init", "data", "train")}
  scalars_Kx1 = jnp.asarray([[a] for a, _ in variants])
  chex.clear_trace_counter()
  group = sweep.make_group_train(tr, ("loss.alpha",), max_traces=1)
  params_K, loss_KxC = group(keys_K["init"], scalars_Kx1, tr.train_data, keys_K["data"], keys_K["train"])

  tr_alpha = train.make_trainer(config.apply_overrides(cfg, [f"loss.alpha={alphas[1]}"]))
  run = train.make_run_steps(tr_alpha)
  for k in (3,):  # alpha 1.7, seed 1: neither index 0 of the group nor its defaults
    state = train.init_state(tr_alpha, keys[k]["init"])
    losses = []
    for _ in range(tr.total_steps // cfg.train.steps_per_call):
      state, metrics = run(state, tr_alpha.train_data, keys[k]["data"], keys[k]["train"])
      losses.append(float(metrics["loss"]))
    model_k = jax.tree.map(lambda x, k=k: x[k], params_K)
    # attention key biases have a zero gradient (softmax ignores a shift shared by all keys), so what they
    # receive is rounding noise, which Adam scales up to lr-sized steps: they match nothing, by design
    chex.assert_trees_all_close(_without_key_bias(model_k), _without_key_bias(train.eval_params(cfg, state)),
                                rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(loss_KxC[k], losses, rtol=1e-5)
  assert not np.allclose(loss_KxC[0], loss_KxC[2])  # alpha is used: same seed, other alpha, other loss
  assert not np.allclose(loss_KxC[2], loss_KxC[3])  # seeds differ

  swapped = group(keys_K["init"][::-1], scalars_Kx1[::-1], tr.train_data, keys_K["data"][::-1],
                  keys_K["train"][::-1])  # no retrace (max_traces=1); model order follows the inputs
  np.testing.assert_allclose(swapped[1][::-1], loss_KxC, rtol=1e-6)


def test_chunked_and_cached_groups_equal_one_graph(tmp_path, monkeypatch):
  """chunk=c trains the same K models as one graph does, c at a time; cache_dir keeps each chunk and a
  second call loads them instead of training (a study cut off goes on where it stopped)."""
  cfg = config.apply_overrides(config.load("bimodal:smoke"), ["train.num_steps=10"])
  seeds, scalars = (0, 1), {"loss.alpha": (1.0, 1.7)}
  whole = sweep.train_group(cfg, seeds, scalars)
  cache = tmp_path / "cache"
  monkeypatch.setattr(sweep.report, "git_commit", lambda: "aaaa111")
  first = sweep.train_group(cfg, seeds, scalars, chunk=2, cache_dir=cache)  # 2 + 2 models, one compile
  assert first.variants == whole.variants and first.seconds["cached_models"] == 0
  assert first.commits == ("aaaa111",)
  # atol 1e-5: two vmap widths compile into other CPU kernels, and Adam turns their float32 rounding in the
  # near-zero gradients of the zero-initialised modulations into parameter differences of up to ~3e-6 in
  # 10 steps; another model (seed or alpha) differs by 1e-2 or more
  chex.assert_trees_all_close(_without_key_bias(first.params_K), _without_key_bias(whole.params_K),
                              rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(first.loss_CxK, whole.loss_CxK, rtol=1e-5)
  files = sorted(cache.glob("group_*.msgpack"))
  assert len(files) == 2

  def no_training(*args, **kwargs):
    raise AssertionError("trained although every chunk is cached")
  monkeypatch.setattr(sweep, "make_group_train", no_training)
  again = sweep.train_group(cfg, seeds, scalars, chunk=2, cache_dir=cache)
  assert again.seconds["cached_models"] == 4 and again.seconds["train_s"] == first.seconds["train_s"]
  chex.assert_trees_all_equal(jax.device_get(again.params_K), jax.device_get(first.params_K))
  np.testing.assert_array_equal(again.loss_CxK, first.loss_CxK)
  monkeypatch.undo()

  # cut off after the first chunk (its file names the chunk's models, not their order: remove the second's)
  sweep._cache_path(cache, cfg, first.variants[2:]).unlink()  # the next call, at another commit, trains it
  monkeypatch.setattr(sweep.report, "git_commit", lambda: "bbbb222")
  resumed = sweep.train_group(cfg, seeds, scalars, chunk=2, cache_dir=cache)
  assert resumed.seconds["cached_models"] == 2 and len(list(cache.glob("group_*.msgpack"))) == 2
  assert resumed.commits == ("aaaa111", "bbbb222")  # the cached chunk names the code that trained it
  assert "commit aaaa111/bbbb222, 2 seeds x 5 episodes" in sweep.caption([resumed], seeds, 5)
  chex.assert_trees_all_close(resumed.params_K, first.params_K, rtol=1e-6, atol=1e-7)
  other = sweep.train_group(cfg, seeds, {"loss.alpha": (1.0, 1.2)}, chunk=2, cache_dir=cache)
  assert other.seconds["cached_models"] == 2  # alpha 1.0's chunk is the same models; 1.2's is new
  assert len(list(cache.glob("group_*.msgpack"))) == 3


def test_optimiser_and_ema_scalars_in_one_graph_equal_a_separate_run():
  """Learning rate, weight decay and the EMA's schedule vary inside a group too: the variant that changes all
  four trains exactly as ``train.make_run_steps`` with those values set in the config."""
  cfg = config.apply_overrides(config.load("bimodal:smoke"), ["train.num_steps=10"])
  changed = {"optim.lr": 3e-3, "optim.weight_decay": 0.1, "ema.max_decay": 0.5, "ema.power": 1.0}
  scalars = {p: (float(cfg[p.split(".")[0]][p.split(".")[1]]), v) for p, v in changed.items()}
  tr = train.make_trainer(cfg)
  keys = train.keys(cfg)
  keys_K = {p: jnp.stack([keys[p]] * 2) for p in ("init", "data", "train")}
  params_K, loss_KxC = sweep.make_group_train(tr, tuple(scalars))(
      keys_K["init"], jnp.asarray(list(zip(*scalars.values())), jnp.float32), tr.train_data,
      keys_K["data"], keys_K["train"])

  tr_changed = train.make_trainer(config.apply_overrides(cfg, [f"{p}={v}" for p, v in changed.items()]))
  run, state, losses = train.make_run_steps(tr_changed), train.init_state(tr_changed, keys["init"]), []
  for _ in range(tr.total_steps // cfg.train.steps_per_call):
    state, metrics = run(state, tr_changed.train_data, keys["data"], keys["train"])
    losses.append(float(metrics["loss"]))
  np.testing.assert_allclose(loss_KxC[1], losses, rtol=1e-5)
  model_1 = _without_key_bias(jax.tree.map(lambda x: x[1], params_K))
  # atol: float32 rounding of the vmapped graph (the causal mask's softmax fuses differently), 2.7e-6 at
  # most; the other variant's lr / decay / EMA values move them by up to 4.5e-3
  chex.assert_trees_all_close(model_1, _without_key_bias(train.eval_params(tr_changed.cfg, state)),
                              rtol=1e-5, atol=1e-5)
  assert not np.allclose(loss_KxC[0], loss_KxC[1])  # the defaults (variant 0) train differently


def test_only_shape_free_scalars_vary_inside_a_group():
  cfg = config.load("bimodal:smoke")
  assert sweep.with_scalars(cfg, {"loss.alpha": 1.5}).loss.alpha == 1.5 and cfg.loss.alpha == 1.0
  with pytest.raises(ValueError, match="separate groups"):
    sweep.with_scalars(cfg, {"model.head_width": 128})
  with pytest.raises(ValueError, match="one value per variant"):
    sweep.train_group(cfg, (0,), {"loss.alpha": (1.0, 2.0), "loss.num_samples": (2,)})


@flax.struct.dataclass
class _State:
  obs: dict
  reward: jax.Array
  done: jax.Array
  metrics: dict
  info: dict


class _DriftEnv:
  """A stand-in for PushT with its observation and metric names: the agent moves half way to each action;
  reward is closeness to the centre. Compiles in a second, so the evaluator's bookkeeping can be checked."""

  def _state(self, pos_2, rest_3, max_reward, steps):
    reward = jnp.exp(-jnp.linalg.norm(pos_2 - 256.0) / 100.0)
    max_reward = jnp.maximum(max_reward, reward)
    obs = {"state": jnp.concatenate([pos_2, rest_3]), "keypoint": pos_2 + jnp.arange(18.0).reshape(9, 2)}
    metrics = {"max_reward": max_reward, "max_coverage": max_reward, "coverage": reward,
               "nonfinite": jnp.zeros(())}
    return _State(obs, reward, jnp.zeros((), bool), metrics, {"steps": steps})

  # PushT's evaluation episodes and per-episode results (the metric names are PushT's)
  initial_states = staticmethod(pusht_env.PushT.initial_states)
  episode_results = pusht_env.PushT.episode_results

  def reset_to(self, init_5):
    return self._state(init_5[:2], init_5[2:], jnp.zeros(()), jnp.zeros((), jnp.int32))

  def step(self, s, action_2):
    pos_2 = 0.5 * (s.obs["state"][:2] + action_2)
    return self._state(pos_2, s.obs["state"][2:], s.metrics["max_reward"], s.info["steps"] + 1)


def _untrained_group(name, overrides, num_models, seed):
  cfg = config.apply_overrides(config.load("pusht:smoke"), ["eval.max_steps=16"] + overrides)
  rng = np.random.default_rng(0)
  stats = {"obs": normalize.fit(rng.uniform(0, 512, (64, 20))),
           "action": normalize.fit(rng.uniform(0, 512, (64, 2)))}
  pol = policy.from_config(cfg, stats, 2)
  # random weights of the right shapes from NumPy: initialising under XLA costs a compile per group
  shapes = jax.eval_shape(lambda: policy_net.init_params(pol.net, jax.random.key(0), 20))
  rng = np.random.default_rng(seed)
  params_K = jax.tree.map(lambda x: jnp.asarray(rng.normal(0.0, 0.2, (num_models,) + x.shape), x.dtype),
                          shapes)
  variants = [{"seed": i} for i in range(num_models)]
  return sweep.Trained(name, cfg, None, pol, params_K, variants, np.zeros((0, num_models)), {})


def test_all_groups_in_one_graph_equal_each_group_alone(monkeypatch):
  env = _DriftEnv()
  monkeypatch.setattr(evaluate, "make_env", lambda cfg: env)
  groups = [_untrained_group("a", [], 2, 1),
            _untrained_group("b", ["model.head_width=32", "model.head_depth=2"], 3, 2)]
  key = jax.random.key(3)
  together, traces, _ = sweep.evaluate_groups(groups, 5, key, record=True)
  assert [len(r) for r in together] == [2, 3]
  g = groups[1]  # the second group's rows start after the first's: the slicing is what can go wrong
  alone, _, _ = evaluate.evaluate_params(g.policy, env, g.params_K, 5, key, g.cfg.eval.max_steps)
  for mine, ref in zip(together[1], alone):
    for name in ("max_reward", "final_coverage", "length"):
      np.testing.assert_allclose(mine[name], ref[name], rtol=1e-5, atol=1e-6)
  assert not np.allclose(together[0][0]["final_coverage"], together[1][0]["final_coverage"])
  # the recorded states (K, E, T, 5) are each model's own: the last one gives its final reward
  assert [t.shape for t in traces] == [(2, 5, 16, 5), (3, 5, 16, 5)]
  for results, states_KxExTx5 in zip(together, traces):
    for res, states_ExTx5 in zip(results, states_KxExTx5):
      reward_E = np.exp(-np.linalg.norm(states_ExTx5[:, -1, :2] - 256.0, axis=-1) / 100.0)
      np.testing.assert_allclose(res["final_coverage"], reward_E, rtol=1e-5)


class _BoundedDriftEnv(_DriftEnv):
  episode_chunk = 10  # as the arm tasks on CPU (envs/robomimic/task.py): at most 10 envs per vmapped step


def _noiseless(group):
  """The group with its policy's noise off: its chunks then act alike whatever key each chunk draws."""
  return dataclasses.replace(group, policy=dataclasses.replace(group.policy, noise_scale=0.0))


def _spy_chunks(monkeypatch):
  """Record the chunk width of every ``evaluate.in_chunks`` call from here on."""
  widths, real = [], evaluate.in_chunks

  def spy(rollout, chunk, record=0):
    widths.append(chunk)
    return real(rollout, chunk, record)

  monkeypatch.setattr(evaluate, "in_chunks", spy)
  return widths


def test_groups_on_a_bounded_env_run_every_model_on_each_chunk_of_episodes(monkeypatch):
  """5 models x 5 episodes where the env takes 10 envs at a time (four Lift models x 250 episodes hang
  XLA's CPU runtime): 3 chunks of 2 episodes of all 5 models, the last padded, and per model the same
  per-episode results and recorded states as all 25 envs in one batch."""
  groups = [_noiseless(_untrained_group("a", [], 2, 1)),
            _noiseless(_untrained_group("b", ["model.head_width=32", "model.head_depth=2"], 3, 2))]
  key = jax.random.key(3)
  widths = _spy_chunks(monkeypatch)
  monkeypatch.setattr(evaluate, "make_env", lambda cfg: _DriftEnv())
  whole, whole_traces, _ = sweep.evaluate_groups(groups, 5, key, record=True)
  monkeypatch.setattr(evaluate, "make_env", lambda cfg: _BoundedDriftEnv())
  chunked, chunked_traces, _ = sweep.evaluate_groups(groups, 5, key, record=True)
  assert widths == [None, 10]  # 10 // 5 models = 2 episodes per chunk, all five models in each
  assert [t.shape for t in chunked_traces] == [(2, 5, 16, 5), (3, 5, 16, 5)]
  for got_g, want_g, got_t, want_t in zip(chunked, whole, chunked_traces, whole_traces):
    np.testing.assert_allclose(got_t, want_t, rtol=1e-5, atol=1e-4)
    for got, want in zip(got_g, want_g):
      assert set(got) == set(want) and got["max_reward"].shape == (5,)
      for name in ("max_reward", "final_coverage", "length"):
        np.testing.assert_allclose(got[name], want[name], rtol=1e-5, atol=1e-6)
  assert not np.allclose(chunked[1][0]["final_coverage"], chunked[1][2]["final_coverage"])  # models differ


def test_stacked_checkpoints_on_a_bounded_env_share_its_bound(monkeypatch):
  """``evaluate_params`` vmaps its chunked rollout over the K variants, so each chunk holds bound // K
  episodes of each; the results are those of one unbounded batch."""
  assert evaluate.episodes_per_chunk(_BoundedDriftEnv(), 3) == 3
  assert evaluate.episodes_per_chunk(_BoundedDriftEnv(), 20) == 1
  assert evaluate.episodes_per_chunk(_DriftEnv(), 3) is None
  g = _untrained_group("b", ["model.head_width=32", "model.head_depth=2"], 3, 2)
  widths = _spy_chunks(monkeypatch)
  key, noiseless_K = jax.random.key(5), np.zeros(3)  # each variant's noise scale: 0, no draws
  whole, _, _ = evaluate.evaluate_params(g.policy, _DriftEnv(), g.params_K, 7, key, 16,
                                         noise_scale_K=noiseless_K)
  chunked, _, _ = evaluate.evaluate_params(g.policy, _BoundedDriftEnv(), g.params_K, 7, key, 16,
                                           noise_scale_K=noiseless_K)
  assert widths == [None, 3]
  for got, want in zip(chunked, whole):
    for name in ("max_reward", "final_coverage", "length"):
      np.testing.assert_allclose(got[name], want[name], rtol=1e-5, atol=1e-6)


def test_evaluations_run_the_config_s_noise_scale_unless_told_otherwise():
  """``model.noise_scale`` reaches the policy, and ``evaluate_params`` without per-variant scales runs it:
  at 0 the episodes are those of explicit zeros, whatever the key; at 1 they differ."""
  g = _untrained_group("z", ["model.head_width=32", "model.head_depth=2", "model.noise_scale=0.0"], 2, 2)
  assert g.policy.noise_scale == 0.0
  assert _untrained_group("d", [], 1, 0).policy.noise_scale == 1.0
  env, key = _DriftEnv(), jax.random.key(5)
  default, _, _ = evaluate.evaluate_params(g.policy, env, g.params_K, 6, key, 16)
  other_key, _, _ = evaluate.evaluate_params(g.policy, env, g.params_K, 6, jax.random.key(6), 16)
  zeros, _, _ = evaluate.evaluate_params(g.policy, env, g.params_K, 6, key, 16, noise_scale_K=np.zeros(2))
  ones, _, _ = evaluate.evaluate_params(g.policy, env, g.params_K, 6, key, 16, noise_scale_K=np.ones(2))
  for d, o, z in zip(default, other_key, zeros):
    np.testing.assert_allclose(d["final_coverage"], z["final_coverage"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(o["final_coverage"], z["final_coverage"], rtol=1e-5, atol=1e-6)
  assert not np.allclose(default[0]["final_coverage"], ones[0]["final_coverage"])


def _fake_group(name, variants, per_model):
  return sweep.Trained(name, ml_collections.ConfigDict(), None, None, None, variants, None, {}), per_model


def test_table_averages_each_variant_over_its_seeds():
  variants = [{"seed": s, "loss.alpha": a} for a in (1.0, 2.0) for s in (0, 1, 2)]
  success = [np.array(x, np.float32) for x in ([1, 0, 1, 1], [1, 1, 1, 1], [0, 0, 1, 1],
                                                  [0, 0, 0, 0], [0, 0, 0, 1], [1, 0, 0, 0])]
  results = [{"success": s, "max_reward": 0.5 * s + 0.25} for s in success]
  group, per_model = _fake_group("g", variants, results)
  rows = sweep.table([group], [per_model])
  assert [(r["loss.alpha"], r["seeds"]) for r in rows] == [(1.0, [0, 1, 2]), (2.0, [0, 1, 2])]
  assert rows[0]["success_per_seed"] == [0.75, 1.0, 0.5] and rows[0]["success"] == pytest.approx(0.75)
  assert rows[1]["success"] == pytest.approx(1 / 6)
  half = 4.303 * np.std([0.75, 1.0, 0.5], ddof=1) / math.sqrt(3)  # t(0.975, 2 dof)
  np.testing.assert_allclose(rows[0]["success_ci95"], (0.75 - half, 0.75 + half), rtol=1e-4)
  assert rows[0]["success_pooled_ci95"] == evaluate.confidence_interval(np.concatenate(success[:3]))
  assert rows[0]["episodes"] == 4 and "0.750" in sweep.format_table(rows, label="loss.alpha")
  assert all(math.isnan(x) for x in sweep.seed_interval([0.5]))


def test_notebook_settings_from_the_environment():
  smoke = sweep.notebook_settings({})
  assert smoke["size"] == "smoke" and smoke["variant"] == "smoke" and smoke["pusht_overrides"] == ()
  full = sweep.notebook_settings({"EJAX_NOTEBOOK_SIZE": "full", "EJAX_NOTEBOOK_STEPS": "50",
                                  "EJAX_NOTEBOOK_PUSHT_SET": "--set data.format=robomimic_hdf5 --set "
                                                             "data.action_key=actions"})
  assert len(full["seeds"]) >= 3 and full["episodes"] >= 500
  assert full["pusht_overrides"] == ("train.num_steps=50", "data.format=robomimic_hdf5",
                                     "data.action_key=actions")
  cfg = sweep.load_config("pusht", full)
  assert (cfg.train.num_steps, cfg.data.format) == (50, "robomimic_hdf5")
  assert cfg.model.compute_dtype == "bfloat16"
  assert sweep.load_config("bimodal", full).data.format == "synthetic_bimodal"  # PushT overrides only
  with pytest.raises(ValueError, match="smoke, full"):
    sweep.notebook_settings({"EJAX_NOTEBOOK_SIZE": "huge"})
  assert smoke["group_options"] == {"chunk": 0, "cache_dir": None}
  assert full["group_options"] == {"chunk": 6, "cache_dir": None}
  cached = sweep.notebook_settings({"EJAX_NOTEBOOK_SIZE": "full", "EJAX_NOTEBOOK_CHUNK": "4",
                                    "EJAX_NOTEBOOK_CACHE": "runs/nb"})
  assert cached["group_options"] == {"chunk": 4, "cache_dir": "runs/nb"}


def test_a_figure_caption_folds_to_its_panel():
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, (narrow, _) = plt.subplots(1, 2, figsize=(6, 3))
  caption = "gpu:NVIDIA H100 80GB HBM3 x1, batch 1024, commit 1900e09, 3 seeds x 500 episodes"
  folded = sweep.wrap_to_axes(narrow, f"PushT success vs width\n{caption}", fontsize=8)
  lines = folded.split("\n")
  assert lines[0] == "PushT success vs width" and len(lines) > 2  # the caption took more than one line
  assert " ".join(lines[1:]) == caption  # folded at spaces, nothing lost
  wide = plt.figure(figsize=(12, 3)).add_subplot()
  assert sweep.wrap_to_axes(wide, caption, fontsize=8) == caption  # it fits: left alone
  plt.close("all")
