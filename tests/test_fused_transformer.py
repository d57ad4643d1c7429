"""The fused Pallas transformer (Pallas's interpreter on the CPU): the same function as flax's stack, for
every attention pattern and both kernel layouts, in fp32 and bf16, through PolicyNet, and its gradient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import perturbed

from ejax.model import fused_transformer, policy_net, transformer


def stacks(impl, dtype=jnp.float32):
  return transformer.Transformer(depth=2, width=32, num_heads=2, mlp_ratio=4, dtype=dtype,
                                 attention_impl=impl)


def run(impl, params, x_BxLxD, mask_LxL, dtype=jnp.float32):
  """The stack's output, jitted (op by op, Pallas's interpreter compiled each step of the kernels alone)."""
  return jax.jit(lambda p, x, m: stacks(impl, dtype).apply({"params": p}, x, m))(params, x_BxLxD, mask_LxL)


@pytest.fixture(scope="module")
def setup():
  x_BxLxD = jax.random.normal(jax.random.key(0), (3, 18, 32))  # 18 tokens: padded to 32 inside
  params = perturbed(stacks("flax").init(jax.random.key(1), x_BxLxD, np.ones((18, 18), bool))["params"])
  return x_BxLxD, params


@pytest.mark.parametrize("pattern, layout", [(p, "layers") for p in transformer.ATTENTION_PATTERNS]
                         + [("causal", "stack")])
def test_fused_stack_is_flax_stack(setup, pattern, layout, monkeypatch):
  monkeypatch.setenv("EJAX_PALLAS_LAYOUT", layout)
  # width 32, hidden 128: 2 column blocks per projection, 4 MLP chunks (the layers layout's grids and loop)
  monkeypatch.setenv("EJAX_PALLAS_COLS", "16")
  monkeypatch.setenv("EJAX_PALLAS_MLP_CHUNK", "32")
  x_BxLxD, params = setup
  mask_LxL = transformer.attention_mask(pattern, 2, 16)
  want = run("flax", params, x_BxLxD, mask_LxL)
  got = run("pallas", params, x_BxLxD, mask_LxL)
  np.testing.assert_allclose(got, want, atol=2e-5)
  ref = jax.jit(lambda p, x, m: fused_transformer.reference(fused_transformer.pack(p, 2, jnp.float32), x, m))(
      params, x_BxLxD, mask_LxL)
  np.testing.assert_allclose(ref, want, atol=2e-5)
  # the mask reaches the kernel: the first token, which sees only itself under causal, differs from full
  if pattern == "causal":
    full = run("pallas", params, x_BxLxD, transformer.attention_mask("full", 2, 16))
    assert float(jnp.abs(full[:, 0] - got[:, 0]).max()) > 1e-2


def test_fused_stack_in_bf16_is_as_close_to_fp32_as_flax_bf16(setup):
  """bf16 matmul inputs, fp32 residual stream: no farther from the fp32 result than flax's own bf16 stack."""
  x_BxLxD, params = setup
  mask_LxL = transformer.attention_mask("dpt", 2, 16)
  exact = run("flax", params, x_BxLxD, mask_LxL)
  flax_err = jnp.abs(run("flax", params, x_BxLxD, mask_LxL, jnp.bfloat16) - exact).max()
  fused = run("pallas", params, x_BxLxD, mask_LxL, jnp.bfloat16)
  assert fused.dtype == jnp.bfloat16
  assert 0 < float(jnp.abs(fused - exact).max()) <= float(flax_err) * 1.5


def test_fused_stack_gradient_is_flax_gradient(setup):
  x_BxLxD, params = setup
  mask_LxL = transformer.attention_mask("causal", 2, 16)

  def loss(impl):
    return lambda p, x: jnp.sum(jnp.sin(stacks(impl).apply({"params": p}, x, mask_LxL)))

  want = jax.jit(jax.grad(loss("flax"), argnums=(0, 1)))(params, x_BxLxD)
  got = jax.jit(jax.grad(loss("pallas"), argnums=(0, 1)))(params, x_BxLxD)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, atol=5e-5), got, want)


def test_policy_net_with_fused_stack_draws_the_same_chunks():
  """PolicyNet(attention_impl='pallas'): same parameters (init under either), same chunk for the same key."""
  net = policy_net.PolicyNet(action_dim=2, width=32, depth=2, num_heads=2, head_width=32, noise_dim=8,
                             attention="dpt", attention_impl="pallas")
  params = perturbed(jax.jit(lambda k: policy_net.init_params(net, k, obs_dim=5))(jax.random.key(0)))
  flax_net = net.clone(attention_impl="flax")
  assert jax.tree.map(jnp.shape, params) == jax.tree.map(  # (its shapes: nothing to compile)
      lambda x: x.shape, jax.eval_shape(lambda k: policy_net.init_params(flax_net, k, obs_dim=5),
                                        jax.random.key(0)))
  obs_BxTxO = jax.random.normal(jax.random.key(2), (4, 2, 5))

  def sample(n):  # jitted (op by op, Pallas's interpreter compiled each step of the kernels alone)
    return jax.jit(lambda p, o, k: policy_net.sample(n, p, o, k, 3, "uniform_half"))(params, obs_BxTxO,
                                                                                     jax.random.key(3))
  got, want = sample(net), sample(flax_net)
  assert got.shape == (3, 4, 16, 2)
  np.testing.assert_allclose(got, want, atol=2e-5)


def test_shapes_triton_cannot_tile_are_refused():
  fused_transformer.check_shapes(256, 4, 1024)
  with pytest.raises(ValueError, match="width / num_heads a power of two >= 16, got 8"):
    fused_transformer.check_shapes(32, 4, 128)
  with pytest.raises(ValueError, match="width a power of two >= 16, got 96"):
    fused_transformer.check_shapes(96, 2, 384)


def test_batches_above_max_batch_take_flax_path(setup, monkeypatch):
  """Each sequence's program reads every weight, so a training batch or a vmapped evaluation runs flax's
  stack: the kernel is not called above MAX_BATCH sequences, and is at it."""
  _, params = setup
  calls = []
  real = fused_transformer.apply
  monkeypatch.setattr(fused_transformer, "apply", lambda *a, **k: calls.append(a[1].shape) or real(*a, **k))
  mask_LxL = transformer.attention_mask("causal", 2, 16)
  for batch in (fused_transformer.MAX_BATCH, fused_transformer.MAX_BATCH + 1):
    x_BxLxD = jax.random.normal(jax.random.key(batch), (batch, 18, 32))
    got = run("pallas", params, x_BxLxD, mask_LxL)
    np.testing.assert_allclose(got, run("flax", params, x_BxLxD, mask_LxL), atol=2e-5)
  assert calls == [(fused_transformer.MAX_BATCH, 18, 32)]


@pytest.mark.parametrize("layout, launches, settings", [
    ("stack", 1, "num_stages = 2 : i32, num_warps = 8 : i32"),
    ("layers", 4 * 8, "num_stages = 2 : i32, num_warps = 8 : i32")])
def test_kernel_lowers_to_triton_for_a_cuda_gpu(layout, launches, settings, monkeypatch):
  """Without a GPU: the paper's stack (8 x 256, 4 heads, bf16, 18 tokens) lowers through Pallas's Triton
  path for CUDA, one Triton call (stack) or four per block (layers) with the default launch settings.
  (Compiling it to PTX needs the GPU.)"""
  from jax import export
  monkeypatch.setenv("EJAX_PALLAS_LAYOUT", layout)
  net = transformer.Transformer(depth=8, width=256, num_heads=4, mlp_ratio=4, dtype=jnp.bfloat16)
  x_BxLxD = jnp.zeros((1, 18, 256))
  mask_LxL = transformer.attention_mask("causal", 2, 16)
  params = jax.tree.map(lambda a: a.astype(jnp.bfloat16), net.init(jax.random.key(0), x_BxLxD, mask_LxL))
  fused = jax.jit(lambda p, x: fused_transformer.apply(p, x, mask_LxL, 4, jnp.bfloat16, False))
  exported = export.export(fused, platforms=["cuda"], disabled_checks=[
      export.DisabledSafetyCheck.custom_call("__gpu$xla.gpu.triton")])(params["params"], x_BxLxD)
  text = exported.mlir_module()
  assert text.count("@__gpu$xla.gpu.triton(") == launches
  assert text.count(settings) == launches
  assert exported.out_avals[0].shape == (1, 18, 256)


def test_unknown_layout_is_refused(monkeypatch):
  monkeypatch.setenv("EJAX_PALLAS_LAYOUT", "rows")
  with pytest.raises(ValueError, match="EJAX_PALLAS_LAYOUT='rows'; valid: \\('layers', 'stack'\\)"):
    fused_transformer.tuning()
