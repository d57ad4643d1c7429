"""The energy head as Pallas kernels (Pallas's interpreter on the CPU): the same function as flax's head, per
step and per chunk noise, fp32 and bf16, its gradient, when it is taken, and that it lowers to Triton."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import perturbed

from ejax.model import energy_head, fused_head, policy_net


def head(impl="flax", dtype=jnp.float32, **kw):
  return energy_head.EnergyHead(action_dim=2, depth=2, width=64, dtype=dtype, impl=impl, **kw)


def run(h, params, z, noise):
  """``h``'s actions, jitted (op by op, Pallas's interpreter compiled each step of the kernels alone)."""
  return jax.jit(lambda p, z, n: h.apply({"params": p}, z, n))(params, z, noise)


@pytest.fixture(scope="module")
def setup():
  z_1xBxHxD = jax.random.normal(jax.random.key(0), (1, 2, 16, 32))
  noise_SxBxHxN = jax.random.uniform(jax.random.key(1), (3, 2, 16, 8), minval=-0.5, maxval=0.5)
  params = perturbed(head().init(jax.random.key(2), z_1xBxHxD, noise_SxBxHxN)["params"])
  return z_1xBxHxD, noise_SxBxHxN, params


@pytest.fixture(autouse=True)
def four_column_blocks(monkeypatch):
  monkeypatch.setenv("EJAX_PALLAS_COLS", "16")  # width 64: every Dense a grid of 4 programs,
  monkeypatch.setenv("EJAX_PALLAS_MLP_CHUNK", "32")  # and the modulated products loops of 2 slices


@pytest.mark.parametrize("per_step", [True, False])
def test_fused_head_is_flax_head(setup, per_step):
  z, noise, params = setup
  noise = noise if per_step else noise[:, :, :1]  # one draw per chunk, broadcast over its 16 steps
  want = run(head(), params, z, noise)
  got = run(head("pallas"), params, z, noise)
  assert got.shape == want.shape == (3, 2, 16, 2) and got.dtype == jnp.float32
  np.testing.assert_allclose(got, want, atol=2e-5)
  # the noise reaches every sample: S draws, S different actions
  assert float(jnp.abs(got[0] - got[1]).min()) > 0


def test_fused_head_in_bf16_is_as_close_to_fp32_as_flax_bf16(setup):
  z, noise, params = setup
  exact = run(head(), params, z, noise)
  flax_err = jnp.abs(run(head(dtype=jnp.bfloat16), params, z, noise) - exact).max()
  fused_err = jnp.abs(run(head("pallas", jnp.bfloat16), params, z, noise) - exact).max()
  assert 0 < float(fused_err) <= float(flax_err) * 1.5


def test_fused_head_gradient_is_flax_gradient(setup):
  z, noise, params = setup

  def loss(impl):
    return lambda p, z: jnp.sum(jnp.sin(head(impl).apply({"params": p}, z, noise)))

  want = jax.jit(jax.grad(loss("flax"), argnums=(0, 1)))(params, z)
  got = jax.jit(jax.grad(loss("pallas"), argnums=(0, 1)))(params, z)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, atol=5e-5), got, want)


def test_when_the_fused_head_is_taken(setup, monkeypatch):
  """Up to MAX_ROWS rows, adaLN only, unless EJAX_PALLAS_HEAD=0; flax's head otherwise, same result."""
  z, noise, params = setup
  calls = []
  real = fused_head.apply
  monkeypatch.setattr(fused_head, "apply", lambda *a, **k: calls.append(fused_head.rows(a[1], a[2]))
                      or real(*a, **k))
  many = jnp.broadcast_to(noise[:1], (fused_head.MAX_ROWS // 32 + 1, 2, 16, 8))  # 288 rows
  for n in (noise, many):
    np.testing.assert_allclose(run(head("pallas"), params, z, n), run(head(), params, z, n), atol=2e-5)
  assert calls == [96]
  monkeypatch.setenv("EJAX_PALLAS_HEAD", "0")
  run(head("pallas"), params, z, noise)
  assert calls == [96]
  monkeypatch.delenv("EJAX_PALLAS_HEAD")
  concat = head("pallas", conditioning="concat")
  concat.apply(concat.init(jax.random.key(0), z, noise), z, noise)
  assert calls == [96]


def test_policy_net_under_pallas_runs_the_fused_head(monkeypatch):
  """PolicyNet(attention_impl='pallas') samples through the fused head (and stack): the same chunks."""
  calls = []
  real = fused_head.apply
  monkeypatch.setattr(fused_head, "apply", lambda *a, **k: calls.append(a[2].shape) or real(*a, **k))
  net = policy_net.PolicyNet(action_dim=2, width=32, depth=2, num_heads=2, head_width=64, noise_dim=8,
                             attention_impl="pallas")
  params = perturbed(jax.jit(lambda k: policy_net.init_params(net, k, obs_dim=5))(jax.random.key(0)))
  obs_BxTxO = jax.random.normal(jax.random.key(2), (1, 2, 5))

  def sample(n):  # jitted (op by op, Pallas's interpreter compiled each step of the kernels alone)
    return jax.jit(lambda p, o, k: policy_net.sample(n, p, o, k, 2, "uniform_half"))(params, obs_BxTxO,
                                                                                     jax.random.key(3))
  got = sample(net)
  assert calls == [(2, 1, 16, 8)]
  want = sample(net.clone(attention_impl="flax"))
  assert got.shape == (2, 1, 16, 2)
  np.testing.assert_allclose(got, want, atol=2e-5)


def test_fused_head_lowers_to_triton_for_a_cuda_gpu(monkeypatch):
  """Without a GPU: the paper's head (3 x 512, z 256, noise 64, bf16, 16 rows) lowers through Pallas's
  Triton path for CUDA as 2 x 3 + 3 = 9 Triton calls."""
  from jax import export
  monkeypatch.delenv("EJAX_PALLAS_COLS")
  monkeypatch.delenv("EJAX_PALLAS_MLP_CHUNK")
  paper = energy_head.EnergyHead(action_dim=2, depth=3, width=512, dtype=jnp.bfloat16)
  z, noise = jnp.zeros((1, 1, 16, 256)), jnp.zeros((1, 1, 16, 64))
  params = paper.init(jax.random.key(0), z, noise)["params"]
  fused = jax.jit(lambda p, z, n: fused_head.apply(p, z, n, paper, False))
  exported = export.export(fused, platforms=["cuda"], disabled_checks=[
      export.DisabledSafetyCheck.custom_call("__gpu$xla.gpu.triton")])(params, z, noise)
  assert exported.mlir_module().count("@__gpu$xla.gpu.triton(") == 9
  assert exported.out_avals[0].shape == (1, 1, 16, 2)


def test_paper_policy_under_pallas_lowers_to_41_triton_launches(monkeypatch):
  """`--exp pusht` with model.attention_impl=pallas, traced as on a GPU: the batch-1 sampler is the 8 blocks'
  32 launches and the head's 9 (so PolicyNet wires both fused paths at the paper's sizes)."""
  from jax import export

  from ejax import config
  cfg = config.load("pusht")
  cfg.model.attention_impl, cfg.model.compute_dtype = "pallas", "bfloat16"
  net = policy_net.build(cfg.model, 2, cfg.data.obs_horizon, cfg.data.horizon)
  params = jax.eval_shape(lambda: policy_net.init_params(net, jax.random.key(0), 20))
  monkeypatch.delenv("EJAX_PALLAS_COLS")
  monkeypatch.delenv("EJAX_PALLAS_MLP_CHUNK")
  monkeypatch.setattr(jax, "default_backend", lambda: "gpu")  # the kernels' Triton path, not the interpreter
  sample = jax.jit(lambda p, o: policy_net.sample(net, p, o, jax.random.key(1), 1, "uniform_half"))
  exported = export.export(sample, platforms=["cuda"], disabled_checks=[
      export.DisabledSafetyCheck.custom_call("__gpu$xla.gpu.triton")])(params, jnp.zeros((1, 2, 20)))
  assert exported.mlir_module().count("@__gpu$xla.gpu.triton(") == 41
  assert exported.out_avals[0].shape == (1, 1, 16, 2)
