"""The image encoder: shapes, parameter count of a ResNet-18 trunk, GroupNorm independence from the batch,
spatial softmax as an expected position, crops."""

import jax
import jax.numpy as jnp
import numpy as np

from ejax.model import resnet


def test_shapes_and_size():
  net = resnet.ResNet18(feature_dim=64)
  img = jax.random.uniform(jax.random.key(0), (2, 84, 84, 3))
  params = net.init(jax.random.key(1), img)
  out = jax.jit(net.apply)(params, img)
  assert out.shape == (2, 64) and np.all(np.isfinite(out))
  n = sum(x.size for x in jax.tree.leaves(params))
  assert 11.0e6 < n < 11.4e6, n  # ResNet-18's 11.2 M conv/norm weights, no fc, plus the keypoint head


def test_each_sample_is_encoded_independently_of_the_batch():
  net = resnet.ResNet18(feature_dim=8, stages=((16, 1), (32, 2)))
  img = jax.random.uniform(jax.random.key(0), (4, 32, 32, 3))
  params = net.init(jax.random.key(1), img)
  full = net.apply(params, img)
  np.testing.assert_allclose(net.apply(params, img[1:2]), full[1:2], atol=1e-5)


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
