"""Min-max normaliser (Diffusion Policy 'limits' mode) and observation specs, on NumPy and JAX arrays."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax.data import normalize, obs_spec


def test_fit_maps_range_to_unit_interval():
  x = np.array([[0.0, 10.0, 5.0], [2.0, 30.0, 5.0], [1.0, 20.0, 5.0]], np.float32)
  stats = normalize.fit(x)
  y = normalize.normalize(x, stats)
  np.testing.assert_allclose(y[:, 0], [-1, 1, 0], atol=1e-6)
  np.testing.assert_allclose(y[:, 1], [-1, 1, 0], atol=1e-6)
  # Constant dim (range < 1e-4): scale 1, offset -min, so it maps to 0 instead of exploding.
  np.testing.assert_allclose(y[:, 2], 0.0)
  assert stats["scale"][2] == 1.0 and stats["offset"][2] == -5.0
  np.testing.assert_allclose(normalize.unnormalize(y, stats), x, rtol=1e-6)
  assert all(v.dtype == np.float32 and v.shape == (3,) for v in stats.values())


def test_nearly_constant_dim_uses_range_eps():
  x = np.array([[1.0], [1.00005]], np.float32)
  stats = normalize.fit(x)
  assert stats["scale"][0] == 1.0
  assert np.abs(normalize.normalize(x, stats)).max() < 1e-4


def test_jax_arrays_and_jit():
  x = np.random.RandomState(0).uniform(-3, 7, (50, 4)).astype(np.float32)
  stats = normalize.fit(x)
  y = jax.jit(normalize.normalize)(jnp.asarray(x)[None], stats)  # (1, 50, 4): broadcasts over lead axes
  assert isinstance(y, jax.Array) and y.shape == (1, 50, 4)
  np.testing.assert_allclose(np.asarray(y[0]), normalize.normalize(x, stats), atol=1e-6)
  back = normalize.unnormalize(y, normalize.from_json(normalize.to_json(stats)))
  np.testing.assert_allclose(np.asarray(back[0]), x, atol=1e-5)


def test_json_roundtrip_nested():
  stats = {"obs": normalize.fit(np.arange(12.0).reshape(6, 2)), "action": normalize.fit(np.ones((3, 1)))}
  text = json.dumps(normalize.to_json(stats))
  back = normalize.from_json(json.loads(text))
  for group in stats:
    for field in normalize.FIELDS:
      np.testing.assert_array_equal(back[group][field], stats[group][field])
      assert back[group][field].dtype == np.float32


def test_fit_rejects_bad_input():
  with pytest.raises(ValueError):
    normalize.fit(np.zeros((0, 3)))
  with pytest.raises(ValueError):
    normalize.fit(np.array([[np.nan]]))


def test_spec_parse():
  assert obs_spec.parse("keypoint") == obs_spec.Spec("keypoint")
  assert obs_spec.parse("state[0:2]") == obs_spec.Spec("state", 0, 2)
  assert obs_spec.parse("state[:2]") == obs_spec.Spec("state", None, 2)
  assert obs_spec.parse(" robot0_eef_pos[-2:] ") == obs_spec.Spec("robot0_eef_pos", -2, None)
  assert str(obs_spec.parse("state[0:2]")) == "state[0:2]"
  for bad in ("state[0]", "state[0:2", "", "a b"):
    with pytest.raises(ValueError):
      obs_spec.parse(bad)
  assert obs_spec.names(("keypoint", "state[0:2]", "state[4:5]")) == ["keypoint", "state"]


def test_select_pusht_order_numpy():
  t = 3
  keypoint = np.arange(t * 18, dtype=np.float32).reshape(t, 9, 2)
  state = 1000 + np.arange(t * 5, dtype=np.float32).reshape(t, 5)
  obs = obs_spec.select({"keypoint": keypoint, "state": state}, ("keypoint", "state[0:2]"))
  assert isinstance(obs, np.ndarray) and obs.shape == (t, 20)
  np.testing.assert_array_equal(obs[1, :4], [keypoint[1, 0, 0], keypoint[1, 0, 1], keypoint[1, 1, 0],
                                             keypoint[1, 1, 1]])  # x0, y0, x1, y1
  np.testing.assert_array_equal(obs[:, 18:], state[:, :2])
  assert obs_spec.dims(("keypoint", "state[0:2]"), {"keypoint": (9, 2), "state": (5,)}) == [18, 2]


def test_select_same_on_batched_jax():
  rng = np.random.RandomState(0)
  keypoint = rng.normal(size=(4, 3, 9, 2)).astype(np.float32)  # (B, To, 9, 2): two batch axes
  state = rng.normal(size=(4, 3, 5)).astype(np.float32)
  specs = ("keypoint", "state[0:2]")
  ref = obs_spec.select({"keypoint": keypoint.reshape(12, 9, 2), "state": state.reshape(12, 5)}, specs)
  out = jax.jit(lambda o: obs_spec.select(o, specs, batch_ndim=2))(
      {"keypoint": jnp.asarray(keypoint), "state": jnp.asarray(state)})
  assert isinstance(out, jax.Array) and out.shape == (4, 3, 20)
  np.testing.assert_array_equal(np.asarray(out).reshape(12, 20), ref)
  env = obs_spec.select({"keypoint": jnp.asarray(keypoint[:, 0]), "state": jnp.asarray(state[:, 0])}, specs)
  np.testing.assert_array_equal(np.asarray(env), ref.reshape(4, 3, 20)[:, 0])


def test_select_errors():
  obs = {"state": np.zeros((2, 5))}
  with pytest.raises(KeyError, match="have \\['state'\\]"):
    obs_spec.select(obs, ("keypoint",))
  with pytest.raises(ValueError, match="selects no features"):
    obs_spec.select(obs, ("state[7:9]",))
  with pytest.raises(ValueError, match="batch shape"):
    obs_spec.select({"a": np.zeros((2, 3)), "b": np.zeros((3, 3))}, ("a", "b"))


def test_rot6d_spec_is_the_rotation_matrix_and_sign_free():
  """rot6d(name[a:b]) turns an (x, y, z, w) quaternion into its rotation matrix's first two rows: by hand for
  a half turn about x (robosuite's gripper pointing down: w = 0, where w >= 0 canonicalisation flips signs),
  the same for q and -q, numpy and jit alike; bad widths and names raise."""
  assert obs_spec.parse("rot6d(object[10:14])") == obs_spec.Spec("object", 10, 14, "rot6d")
  assert str(obs_spec.parse(" rot6d( eef_quat ) ")) == "rot6d(eef_quat)"
  eps = 1e-3  # just past w = 0 on either side: the recorded quaternions differ in every sign
  q_Nx4 = np.array([[1.0, 0, 0, eps], [-1.0, 0, 0, eps], [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)]],
                   np.float32)
  obs = {"eef_quat": q_Nx4, "pos": np.arange(6, dtype=np.float32).reshape(3, 2)}
  out = obs_spec.select(obs, ("pos[1:2]", "rot6d(eef_quat)"))
  assert out.shape == (3, 7) and obs_spec.dims(("rot6d(eef_quat)",), {"eef_quat": (4,)}) == [6]
  np.testing.assert_allclose(out[0, 1:], [1, 0, 0, 0, -1, -2 * eps], atol=1e-5)  # about diag(1, -1, -1)
  np.testing.assert_allclose(out[1, 1:], [1, 0, 0, 0, -1, 2 * eps], atol=1e-5)  # 2 eps apart, q's by ~2
  c = np.cos(np.pi / 4)  # a 45-degree yaw: rows (c, -s, 0), (s, c, 0)
  np.testing.assert_allclose(out[2, 1:], [c, -c, 0, c, c, 0], atol=1e-6)
  flipped = obs_spec.select({"eef_quat": -q_Nx4}, ("rot6d(eef_quat)",))
  np.testing.assert_allclose(flipped, out[:, 1:], atol=1e-6)
  jitted = jax.jit(lambda o: obs_spec.select(o, ("rot6d(eef_quat)",)))({"eef_quat": jnp.asarray(q_Nx4)})
  np.testing.assert_allclose(np.asarray(jitted), out[:, 1:], atol=1e-6)
  with pytest.raises(ValueError, match="rot6d takes 4 features, the slice selects 2"):
    obs_spec.select(obs, ("rot6d(eef_quat[0:2])",))
  with pytest.raises(ValueError, match="unknown transform 'euler'"):
    obs_spec.parse("euler(eef_quat)")
  assert obs_spec.names(("rot6d(object[3:7])", "object[0:3]")) == ["object"]
