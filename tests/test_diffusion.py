"""The diffusion baseline head: DP's schedule, exact samplers, one transformer pass, learning, two modes."""

import math
import tempfile

import chex
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import pytest
from conftest import OPTIMISED

from ejax import config, policy, toy_data, train
from ejax.data import normalize
from ejax.model import diffusion_head, policy_net
from experiments import _base


def smoke(*overrides):
  return config.apply_overrides(config.load("bimodal:smoke"), ["model.head=diffusion", *overrides])


def tiny_net(**overrides):
  cfg = _base.base_config().model
  cfg.update(dict(width=32, depth=2, num_heads=2, head_width=32, head_depth=2, head="diffusion", **overrides))
  return policy_net.build(ml_collections.ConfigDict(cfg), action_dim=2, obs_horizon=2, horizon=16)


def init(net, obs_dim, jitter=0.0):
  """Jitted init (eager init costs seconds of op-by-op dispatch); ``jitter`` > 0 adds random weights in
  place of the zero-initialised modulations, so the denoiser depends on its inputs."""
  def f(key):
    params = policy_net.init_params(net, key, obs_dim)
    leaves, treedef = jax.tree.flatten(params)
    keys = jax.random.split(jax.random.fold_in(key, 1), len(leaves))
    return treedef.unflatten([p + jitter * jax.random.normal(k, p.shape) for p, k in zip(leaves, keys)])
  return jax.jit(f)(jax.random.key(0))


def test_squaredcos_cap_v2_matches_the_diffusers_formula():
  # alpha_bar(s) = cos((s + 0.008) / 1.008 * pi / 2)^2; without the cap, alphas_cumprod[t] telescopes
  # to alpha_bar((t + 1) / T) / alpha_bar(0); the last beta (1 - 0 / alpha_bar(0.99) = 1) is capped at 0.999
  abar = lambda s: math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
  sched = diffusion_head.squaredcos_cap_v2(100)
  for t in (0, 1, 49, 98):
    np.testing.assert_allclose(sched.alphas_cumprod[t], abar((t + 1) / 100) / abar(0), rtol=1e-10)
  np.testing.assert_allclose(sched.betas[0], 1 - abar(0.01) / abar(0), rtol=1e-12)
  assert sched.betas[99] == 0.999
  np.testing.assert_allclose(sched.alphas_cumprod[99], 0.001 * abar(0.99) / abar(0), rtol=1e-10)


def test_inference_timesteps_are_diffusers_leading_spacing():
  t_K, prev_K = diffusion_head.inference_timesteps(100, 10)
  np.testing.assert_array_equal(t_K, np.arange(90, -1, -10))
  np.testing.assert_array_equal(prev_K, np.arange(80, -11, -10))
  t_K, prev_K = diffusion_head.inference_timesteps(100, 100)
  np.testing.assert_array_equal(t_K, np.arange(99, -1, -1))
  with pytest.raises(ValueError):
    diffusion_head.inference_timesteps(100, 0)


def _gaussian_output_moments(sched, num_steps, mu, s, ddim):
  """For data N(mu, s^2) and the exact denoiser every step is affine in x (plus Gaussian noise for DDPM),
  so the output's mean and std follow scalar recursions from x_T ~ N(0, 1): diffusers' step coefficients
  applied to the slopes of E[x0 | x_t] and E[eps | x_t]. The mean's offset from sqrt(acp_t) mu (its
  value if x_T had the right mean) shrinks by the same slope each step."""
  t_K, _ = diffusion_head.inference_timesteps(100, num_steps)
  var, dev = 1.0, -math.sqrt(sched.alphas_cumprod[t_K[0]]) * mu
  for t in t_K:
    prev = t - 100 // num_steps
    a, a_prev = sched.alphas_cumprod[t], sched.alphas_cumprod[prev] if prev >= 0 else 1.0
    v = a * s ** 2 + 1 - a
    slope_x0, slope_eps = math.sqrt(a) * s ** 2 / v, math.sqrt(1 - a) / v
    if ddim:
      c = math.sqrt(a_prev) * slope_x0 + math.sqrt(1 - a_prev) * slope_eps
      var, dev = c ** 2 * var, c * dev
    else:
      beta = 1 - a / a_prev
      c = (math.sqrt(a_prev) * beta * slope_x0 + math.sqrt(1 - beta) * (1 - a_prev)) / (1 - a)
      var, dev = c ** 2 * var + (1 - a_prev) / (1 - a) * beta, c * dev
  return mu + dev, math.sqrt(var)


@pytest.mark.parametrize("ddim, num_steps", [(False, 100), (True, 10)])
def test_samplers_with_the_exact_denoiser_of_a_gaussian(ddim, num_steps):
  """Data N(mu, s^2) per coordinate has a closed-form optimal epsilon predictor. Given it, the samplers
  return the mean and std the step recursion predicts: DDPM-100 close to N(mu, s^2), DDIM-10 narrower
  (a deterministic coarse step shrinks variance, by Cauchy-Schwarz on its two slopes)."""
  sched = diffusion_head.squaredcos_cap_v2(100)
  acp = jnp.asarray(sched.alphas_cumprod, jnp.float32)
  mu, s = np.array([0.3, -0.5]), np.array([0.2, 0.1])

  def eps_fn(x, t):
    a = acp[t]
    return jnp.sqrt(1 - a) * (x - jnp.sqrt(a) * mu) / (a * s ** 2 + 1 - a)

  sampler = diffusion_head.sample_ddim if ddim else diffusion_head.sample_ddpm
  x = jax.jit(lambda k: sampler(eps_fn, sched, k, (40000, 1, 2), num_steps=num_steps))(jax.random.key(0))
  mean, std = np.array([_gaussian_output_moments(sched, num_steps, m, si, ddim) for m, si in zip(mu, s)]).T
  np.testing.assert_allclose(x.mean((0, 1)), mean, atol=0.002)
  np.testing.assert_allclose(x.std((0, 1)), std, rtol=0.02)
  if not ddim:
    np.testing.assert_allclose(mean, mu, atol=0.002)
    np.testing.assert_allclose(std, s, rtol=0.15)


@pytest.mark.parametrize("denoiser", policy_net.DENOISERS)
def test_sampling_shapes_and_clip_for_both_samplers(denoiser):
  net = tiny_net(diffusion_denoiser=denoiser)
  params = init(net, obs_dim=4, jitter=0.3)  # loud enough that x0 predictions leave [-1, 1]
  obs = jax.random.normal(jax.random.key(1), (5, 2, 4))
  for inference, steps in (("ddim", 10), ("ddpm", 100)):
    sample = jax.jit(policy_net.make_sampler(net.clone(inference=inference, inference_steps=steps), "normal"),
                     static_argnums=3)
    acts = sample(params, obs, jax.random.key(2), 3)
    chex.assert_shape(acts, (3, 5, 16, 2))
    assert bool(jnp.all(jnp.isfinite(acts)))
    assert float(jnp.abs(acts).max()) <= 1.0 + 1e-6, inference
    assert float(jnp.abs(acts).min()) < 1.0 - 1e-3  # not all saturated
    assert float(jnp.std(acts, axis=0).mean()) > 0  # different initial noise, different samples


def test_policy_sample_chunk_runs_the_diffusion_sampler():
  cfg = smoke()
  stats = {"obs": normalize.fit(np.array([[-1.0] * 3, [1.0] * 3])),
           "action": normalize.fit(np.array([[0.0, 0.0], [2.0, 2.0]]))}
  pol = policy.from_config(cfg, stats, action_dim=2)
  params = init(pol.net, obs_dim=3)
  chunk = jax.jit(pol.sample_chunk, static_argnums=3)(params, jnp.zeros((4, 2, 3)), jax.random.key(1), 2)
  chex.assert_shape(chunk, (2, 4, cfg.data.horizon, 2))
  assert float(chunk.min()) >= 0.0 - 1e-5 and float(chunk.max()) <= 2.0 + 1e-5  # clip, in env units


def _attention_dots(jaxpr, in_loop=False, found=None):
  """(outside-loop, inside-loop) counts of batched dot_generals: attention's q.k and p.v einsums. The
  heads' Dense layers contract without batch dimensions, so these identify the transformer."""
  found = found if found is not None else [0, 0]
  for eqn in jaxpr.eqns:
    if eqn.primitive.name == "dot_general" and eqn.params["dimension_numbers"][1][0]:
      found[int(in_loop)] += 1
    loop = in_loop or eqn.primitive.name in ("scan", "while")
    for v in eqn.params.values():
      for sub in v if isinstance(v, (tuple, list)) else (v,):
        sub = getattr(sub, "jaxpr", sub)
        if hasattr(sub, "eqns"):
          _attention_dots(sub, loop, found)
  return found


@pytest.mark.parametrize("inference, steps", [("ddim", 10), ("ddpm", 100)])
def test_transformer_runs_once_outside_the_denoising_loop(inference, steps):
  net = tiny_net(inference=inference, inference_steps=steps)
  params = policy_net.init_params(net, jax.random.key(0), obs_dim=4)
  sample = policy_net.make_sampler(net, "normal")
  jaxpr = jax.make_jaxpr(lambda p, o, k: sample(p, o, k, 8))(params, jnp.ones((3, 2, 4)), jax.random.key(0))
  outside, inside = _attention_dots(jaxpr.jaxpr)
  assert (outside, inside) == (2 * net.depth, 0)  # two einsums per layer, once; none in the loop


def test_backbone_denoiser_runs_the_transformer_in_every_denoising_step():
  """DP-T's denoiser: no head parameters, the transformer only inside the sampler's loop, and eps = 0 at
  init (zero-initialised output), depending on x_t and t once the weights move."""
  net = tiny_net(diffusion_denoiser="backbone")
  params = policy_net.init_params(net, jax.random.key(0), obs_dim=4)
  assert "action_head" not in params and {"noisy_in", "time_mlp_0", "eps_out"} <= set(params)
  sample = policy_net.make_sampler(net, "normal")
  jaxpr = jax.make_jaxpr(lambda p, o, k: sample(p, o, k, 8))(params, jnp.ones((3, 2, 4)), jax.random.key(0))
  assert tuple(_attention_dots(jaxpr.jaxpr)) == (0, 2 * net.depth)
  obs, x = jnp.ones((3, 2, 4)), jax.random.normal(jax.random.key(1), (2, 3, 16, 2))
  eps = net.apply({"params": params}, obs, x, timestep=5)
  assert eps.shape == x.shape and float(jnp.abs(eps).max()) == 0.0
  moved = init(net, obs_dim=4, jitter=0.3)
  eps_t5 = net.apply({"params": moved}, obs, x, timestep=5)
  assert float(jnp.abs(eps_t5 - net.apply({"params": moved}, obs, x, timestep=50)).max()) > 1e-3
  assert float(jnp.abs(eps_t5 - net.apply({"params": moved}, obs, 0.5 * x, timestep=5)).max()) > 1e-3
  # each chunk is denoised on its own: chunk (s, b) alone gives the same eps
  alone = net.apply({"params": moved}, obs[1:2], x[1:, 1:2], timestep=5)
  np.testing.assert_allclose(alone[0, 0], eps_t5[1, 1], atol=1e-5)
  with pytest.raises(ValueError, match="unknown diffusion_denoiser"):
    policy_net.init_params(tiny_net(diffusion_denoiser="unet"), jax.random.key(0), obs_dim=4)


@pytest.mark.parametrize("denoiser", policy_net.DENOISERS)
def test_ddpm_loss_is_finite_and_falls(denoiser):
  cfg = smoke("train.num_steps=100", "train.steps_per_call=10", "optim.lr=3e-3", "train.batch_size=128",
              f"model.diffusion_denoiser={denoiser}")
  tr = train.make_trainer(cfg)
  k = train.keys(cfg)
  state = train.init_state(tr, k["init"])
  chex.clear_trace_counter()
  run = train.make_run_steps(tr, max_traces=1)
  losses = []
  for _ in range(10):
    state, m = run(state, tr.train_data, k["data"], k["train"])
    losses.append(float(m["loss"]))
  assert all(np.isfinite(losses)) and "eps_mse" in m
  assert losses[0] > 0.5                                   # epsilon MSE starts near Var(eps) = 1
  assert np.mean(losses[-3:]) < 0.6 * losses[0], losses


@pytest.mark.slow
def test_diffusion_samples_both_modes():
  """The probe of tests/test_multimodal.py: DDIM-10 samples land on the modes in the data's proportion."""
  cfg = config.apply_overrides(config.load("bimodal"), ["model.head=diffusion", "train.num_steps=300",
                                                        "train.ckpt_every=300"])
  with tempfile.TemporaryDirectory() as workdir:
    tr, state = train.train(cfg, workdir, progress=False, compiler_options=OPTIMISED)  # 300 steps: run-bound
  sample = policy_net.make_sampler(tr.net, cfg.model.noise_dist)
  act = sample(train.eval_params(cfg, state), jnp.zeros((2000, 2, cfg.data.obs_dim)), jax.random.key(7), 1)[0]
  mode_NxH, dist_NxH = toy_data.classify_steps(normalize.unnormalize(np.asarray(act), tr.stats["action"]))
  assert np.all(np.abs((mode_NxH == 0).mean(0) - cfg.data.mode_prob) < 0.10), (mode_NxH == 0).mean(0)
  assert (dist_NxH < 0.1).mean() > 0.8, np.median(dist_NxH)
