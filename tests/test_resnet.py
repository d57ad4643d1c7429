"""The image encoder: shapes, parameter count of a ResNet-18 trunk, GroupNorm independence from the batch,
spatial softmax as an expected position, crops."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax.model import resnet


def test_shapes_and_size():
  net = resnet.ResNet18(feature_dim=64)
  img = jax.random.uniform(jax.random.key(0), (2, 84, 84, 3))
  params = jax.jit(net.init)(jax.random.key(1), img)  # (op by op, ResNet-18's init compiled ~100 graphs)
  out = jax.jit(net.apply)(params, img)
  assert out.shape == (2, 64) and np.all(np.isfinite(out))
  n = sum(x.size for x in jax.tree.leaves(params))
  assert 11.0e6 < n < 11.4e6, n  # ResNet-18's 11.2 M conv/norm weights, no fc, plus the keypoint head


def test_each_sample_is_encoded_independently_of_the_batch():
  net = resnet.ResNet18(feature_dim=8, stages=((16, 1), (32, 2)))
  img = jax.random.uniform(jax.random.key(0), (4, 32, 32, 3))
  params = jax.jit(net.init)(jax.random.key(1), img)
  apply = jax.jit(net.apply)
  full = apply(params, img)
  np.testing.assert_allclose(apply(params, img[1:2]), full[1:2], atol=1e-5)


def test_spatial_softmax_finds_a_bright_spot():
  ss = resnet.SpatialSoftmax(num_keypoints=1)
  feat = jnp.zeros((1, 5, 5, 1)).at[0, 4, 0, 0].set(50.0)  # row 4 (bottom), column 0 (left)
  params = {"params": {"keypoints": {"kernel": jnp.ones((1, 1, 1, 1)), "bias": jnp.zeros((1,))}}}
  np.testing.assert_allclose(ss.apply(params, feat), [[-1.0, 1.0]], atol=1e-3)  # (x, y)


def test_crops():
  img = jnp.arange(2 * 6 * 6 * 1, dtype=jnp.float32).reshape(2, 6, 6, 1)
  np.testing.assert_array_equal(resnet.center_crop(img, (4, 4)), img[:, 1:5, 1:5])
  crops = resnet.random_crop(jax.random.key(0), img, (4, 4))
  assert crops.shape == (2, 4, 4, 1)
  for b in range(2):  # each crop is a window of its own image
    windows = [img[b, y:y + 4, x:x + 4] for y in range(3) for x in range(3)]
    assert any(np.array_equal(crops[b], w) for w in windows)


def test_gemm_convolution_is_xla_convolution_with_the_same_parameters():
  """conv_impl="gemm" (each convolution one GEMM over gathered windows) computes what cuDNN's / XLA's
  convolution does, on the parameters nn.Conv made: same tree, same initial values, same output (odd
  sizes, so every stride-2 layer's last window touches the padding)."""
  img = jax.random.uniform(jax.random.key(0), (3, 37, 41, 3))
  xla = resnet.ResNet18(feature_dim=8, num_keypoints=4, stages=((8, 1), (16, 2)))
  gemm = resnet.ResNet18(feature_dim=8, num_keypoints=4, stages=((8, 1), (16, 2)), conv_impl="gemm")
  params = jax.jit(xla.init)(jax.random.key(1), img)  # jitted: op by op, each layer's ops compile one by one
  params_gemm = jax.jit(gemm.init)(jax.random.key(1), img)
  assert jax.tree.structure(params) == jax.tree.structure(params_gemm)
  jax.tree.map(np.testing.assert_array_equal, params, params_gemm)  # the same initialiser at each path
  params = jax.tree.map(lambda p: p + 0.05 * jax.random.normal(jax.random.key(2), p.shape), params)
  np.testing.assert_allclose(jax.jit(gemm.apply)(params, img), jax.jit(xla.apply)(params, img), atol=2e-5,
                             rtol=1e-5)
  for k, s, p in ((7, 2, 3), (3, 1, 1), (3, 2, 1), (1, 2, 0), (1, 1, 0)):  # every shape ResNet-18 uses
    x = jax.random.normal(jax.random.key(k + s), (2, 11, 10, 5))
    w = jax.random.normal(jax.random.key(7), (k, k, 5, 6))
    want = jax.lax.conv_general_dilated(x, w, (s, s), [(p, p), (p, p)],
                                        dimension_numbers=("NHWC", "HWIO", "NHWC"))
    np.testing.assert_allclose(resnet.conv_gemm(x, w, s, p), want, atol=1e-4, rtol=1e-5)


def test_gemm_convolution_trains_like_xla_convolution():
  """The gradient through conv_impl="gemm" (its windows behind an optimisation barrier, which keeps XLA:GPU
  from fusing the gather into a Triton GEMM it cannot compile) is the convolution's gradient."""
  x = jax.random.normal(jax.random.key(0), (2, 11, 10, 5))
  w = jax.random.normal(jax.random.key(1), (3, 3, 5, 6))

  def loss(conv_fn, x, w):
    return jnp.sum(jnp.sin(conv_fn(x, w)))

  def xla_conv(x, w):
    return jax.lax.conv_general_dilated(x, w, (2, 2), [(1, 1), (1, 1)],
                                        dimension_numbers=("NHWC", "HWIO", "NHWC"))

  want = jax.grad(lambda x, w: loss(xla_conv, x, w), argnums=(0, 1))(x, w)
  got = jax.grad(lambda x, w: loss(lambda a, b: resnet.conv_gemm(a, b, 2, 1), x, w), argnums=(0, 1))(x, w)
  for g, e in zip(got, want):
    np.testing.assert_allclose(g, e, atol=1e-4, rtol=1e-5)
  # the barrier is in the compiled program, between the gathered windows and the GEMM
  hlo = jax.jit(lambda x, w: resnet.conv_gemm(x, w, 2, 1)).lower(x, w).as_text()
  assert "optimization_barrier" in hlo


def test_unknown_conv_impl_names_the_valid_ones():
  net = resnet.ResNet18(feature_dim=8, stages=((8, 1),), conv_impl="winograd")
  with pytest.raises(ValueError, match=r"image_conv_impl 'winograd'; valid: \('xla', 'gemm'\)"):
    net.init(jax.random.key(0), jnp.zeros((1, 16, 16, 3)))
