"""Image PushT through the whole path on CPU: recorded frames in the training batch, random crops in
training and the centre crop in evaluation, the smoke config trained and evaluated on frames rendered
inside the rollout graph, and the checkpoint alone rebuilding an image policy."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import env_jit

from ejax import config, datasets, evaluate, policy, train
from ejax.data import zarr_replay
from ejax.model import policy_net


def smoke(pusht_zarr, *overrides):
  return config.apply_overrides(config.load("pusht_image:smoke"), [f"data.path={pusht_zarr}", *overrides])


@pytest.fixture(scope="module")
def trained(pusht_zarr, tmp_path_factory):
  workdir = tmp_path_factory.mktemp("pusht_image")
  # videos and MCAP are tested on the low-dim path (test_pusht_e2e); one re-planning round suffices here
  cfg = smoke(pusht_zarr, "eval.record_episodes=0", "eval.max_steps=8")
  tr, state = train.train(cfg, workdir, progress=False)
  return cfg, tr, state, workdir


def test_batches_hold_the_recorded_frames_of_their_windows(pusht_zarr):
  cfg = smoke(pusht_zarr, "data.augment=")  # DP's episodes alone: window steps index their recorded frames
  # (the mirrored copies' frames: tests/test_data_images.py)
  train_data, _, _, info = datasets.build(cfg.data, cfg.seed)
  assert info["image_shape"] == [96, 96, 3]
  idx_B = jnp.array([0, 7, train_data.num_windows - 1])
  batch = datasets.gather(train_data, idx_B, cfg.data.obs_horizon)
  assert batch["image"].shape == (3, 2, 96, 96, 3) and batch["image"].dtype == jnp.float32
  ds = zarr_replay.read(cfg.data.path, ["img"], uint8_keys=["img"], episodes=info["train_episodes"])
  steps_BxTo = np.asarray(train_data.lowdim.win_WxH)[np.asarray(idx_B), :cfg.data.obs_horizon]
  np.testing.assert_array_equal(np.round(np.asarray(batch["image"]) * 255).astype(np.uint8),
                                ds.data["img"][steps_BxTo])


def test_training_crops_at_random_evaluation_at_the_centre(pusht_zarr):
  cfg = smoke(pusht_zarr)
  net = policy_net.build(cfg.model, 2, cfg.data.obs_horizon, cfg.data.horizon)
  img = jax.random.uniform(jax.random.key(0), (4, 2, 96, 96, 3))
  batch = {"obs": jnp.zeros((4, 2, 2)), "image": img}
  a = train.model_obs(net, batch, jax.random.key(1))["image"]
  b = train.model_obs(net, batch, jax.random.key(2))["image"]
  centre = train.model_obs(net, batch)["image"]
  assert a.shape == b.shape == centre.shape == (4, 2, 84, 84, 3)
  assert not jnp.allclose(a, b)
  np.testing.assert_array_equal(centre, img[:, :, 6:90, 6:90])


def test_smoke_config_trains_and_evaluates_on_frames_rendered_in_the_graph(trained):
  cfg, tr, state, workdir = trained
  assert "resnet" in state.params["encoder"]
  report = json.loads((workdir / "report.json").read_text())
  assert report["final_eval"]["episodes"] == cfg.eval.num_envs and report["final_eval"]["nonfinite"] == 0
  assert np.isfinite([r["train/loss"] for r in map(json.loads, open(workdir / "metrics.jsonl"))
                      if "train/loss" in r]).all()


def test_checkpoint_rebuilds_the_image_policy(trained):
  cfg, _, _, workdir = trained
  pol, params, _ = policy.load(workdir)
  assert pol.image_key == "pixels" and pol.net.image_crop == (84, 84)
  env = evaluate.make_env(cfg)
  state = env_jit(env, jax.vmap(env.reset_to))(jnp.asarray(evaluate.initial_states(2)))
  obs = pol.obs_vector(state.obs)
  assert obs["image"].shape == (2, 96, 96, 3) and obs["image"].dtype == jnp.uint8
  hist = jax.tree.map(lambda x: jnp.repeat(x[:, None], 2, axis=1), obs)
  chunk = jax.jit(pol.sample_chunk)(params, hist, jax.random.key(0))
  assert chunk.shape == (1, 2, cfg.data.horizon, 2) and bool(jnp.isfinite(chunk).all())
  with pytest.raises(KeyError, match="pixels"):
    pol.obs_vector({"state": state.obs["state"], "agent_pos": state.obs["agent_pos"]})


def test_checkpoint_runs_with_its_convolutions_as_gemms(trained, capsys):
  """``policy.load(..., compute=...)`` / ``ejax.evaluate --set``: the checkpoint's network computed another
  way (here the ResNet's convolutions as GEMMs, the batch-1 latency's fast path) is the same function of
  the same parameters; a key that would change the architecture, or an unknown value, is refused."""
  cfg, _, _, workdir = trained
  pol, params, rec = policy.load(workdir)
  pol_g, params_g, rec_g = policy.load(workdir, compute=("model.image_conv_impl=gemm",))
  assert (pol.net.image_conv_impl, pol_g.net.image_conv_impl) == ("xla", "gemm")
  assert rec_g["config"]["model"]["image_conv_impl"] == "xla"  # the record keeps the saving run's config
  jax.tree.map(np.testing.assert_array_equal, params, params_g)
  env = evaluate.make_env(cfg)
  state = env_jit(env, jax.vmap(env.reset_to))(jnp.asarray(evaluate.initial_states(2)))
  hist = jax.tree.map(lambda x: jnp.repeat(x[:, None], 2, axis=1), pol.obs_vector(state.obs))
  want = jax.jit(pol.sample_chunk)(params, hist, jax.random.key(0))
  np.testing.assert_allclose(jax.jit(pol_g.sample_chunk)(params, hist, jax.random.key(0)), want,
                             atol=1e-4, rtol=1e-4)
  with pytest.raises(config.ConfigError, match="only be computed differently"):
    policy.load(workdir, compute=("model.num_heads=2",))
  assert evaluate.main(["--ckpt", str(workdir), "--set", "model.image_conv_impl=winograd"]) == 2
  assert "model.image_conv_impl takes one of xla, gemm" in capsys.readouterr().err
