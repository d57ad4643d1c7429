"""Absolute arm actions (robosuite's control_delta=False, Diffusion Policy's abs_action): the 6-D rotation,
the delta -> absolute conversion driving the arm exactly as the deltas did (MJX and CPU MuJoCo), the
conversion CLI and its errors, the `abs` experiment variant trained and evaluated end to end, and the
smoke configs of the tasks whose default is absolute (can, square)."""

import json

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax import config, policy, train
from ejax.data import abs_actions, robomimic_hdf5
from envs import registry
from envs.robomimic import experts, lift, osc

STEPS = 20


def _random_rotations(n, seed=0):
  aa_Nx3 = np.random.default_rng(seed).normal(size=(n, 3)) * 1.2
  return jax.vmap(osc.axisangle_to_mat)(jnp.asarray(aa_Nx3, jnp.float32))


def test_rot6d_round_trip_and_any_six_numbers_give_a_rotation():
  r_Nx3x3 = _random_rotations(64)
  back = jax.vmap(lambda r: osc.rot6d_to_mat(osc.mat_to_rot6d(r)))(r_Nx3x3)
  np.testing.assert_allclose(back, r_Nx3x3, atol=2e-6)
  noisy_Nx6 = jax.vmap(osc.mat_to_rot6d)(r_Nx3x3) + 0.3 * jax.random.normal(jax.random.key(0), (64, 6))
  m = jax.vmap(osc.rot6d_to_mat)(noisy_Nx6)
  np.testing.assert_allclose(m @ jnp.swapaxes(m, 1, 2), np.broadcast_to(np.eye(3), (64, 3, 3)), atol=1e-5)
  np.testing.assert_allclose(jnp.linalg.det(m), 1.0, atol=1e-5)
  # its first row is the first three numbers' direction (Gram-Schmidt keeps it)
  np.testing.assert_allclose(m[:, 0], noisy_Nx6[:, :3] / jnp.linalg.norm(noisy_Nx6[:, :3], axis=1)[:, None],
                             atol=1e-6)


def test_registry_abs_variants_take_ten_d_actions():
  env = registry.make("lift_abs", max_steps=5)
  assert env.action_mode == "abs" and env.action_size == 10 and registry.make("lift").action_size == 7
  with pytest.raises(ValueError, match="valid: \\['abs', 'delta'\\]"):
    lift.Lift(action_mode="absolute")


@pytest.fixture(scope="module")
def both_runs():
  """Steer toward a pose offset by (3, -2, -4) cm and 0.3 rad about z with delta actions (the experts'
  P-controller at gain 1), closing the gripper from step 10; convert the run to absolute actions from its
  own observations, and run those in the abs env from the same start (one compiled call per run)."""
  env_d, env_a = lift.Lift(max_steps=50), lift.Lift(max_steps=50, action_mode="abs")

  def run(init):
    start = env_d.reset_to(init)
    pos0_3, mat0_3x3 = env_d.eef_pose(start.data)
    target_3 = pos0_3 + jnp.array([0.03, -0.02, -0.04])
    target_mat = osc.axisangle_to_mat(jnp.array([0.0, 0.0, 0.3])) @ mat0_3x3

    def delta_body(state, t):
      a_6, _ = experts.pose_action(state.obs["robot0_eef_pos"], state.obs["robot0_eef_quat"], target_3,
                                   target_mat, 1.0, 1.0)
      a_7 = jnp.concatenate([a_6, jnp.where(t < 10, -1.0, 1.0)[None]])
      new = env_d.step(state, a_7)
      return new, (state.obs["robot0_eef_pos"], state.obs["robot0_eef_quat"], a_7, new.data.qpos)

    _, (pos_Tx3, quat_Tx4, act_Tx7, qpos_d_TxQ) = jax.lax.scan(delta_body, start, jnp.arange(STEPS))
    return start, pos_Tx3, quat_Tx4, act_Tx7, qpos_d_TxQ

  start, pos_Tx3, quat_Tx4, act_Tx7, qpos_d_TxQ = jax.jit(run, compiler_options=env_d.compiler_options)(
      jnp.zeros(7 + lift.Lift.INIT_DIM))
  abs_Tx10 = abs_actions.delta_to_abs(pos_Tx3, quat_Tx4, act_Tx7)

  def abs_run(state, act_Tx10):
    return jax.lax.scan(lambda s, a: (env_a.step(s, a),) * 2, state, act_Tx10)[1].data.qpos

  qpos_a_TxQ = jax.jit(abs_run, compiler_options=env_a.compiler_options)(start, jnp.asarray(abs_Tx10,
                                                                                            jnp.float32))
  return env_a, start, act_Tx7, abs_Tx10, np.asarray(qpos_d_TxQ), np.asarray(qpos_a_TxQ)


def test_absolute_actions_from_the_deltas_drive_the_arm_the_same_way(both_runs):
  _, start, act_Tx7, abs_Tx10, qpos_d, qpos_a = both_runs
  assert abs_Tx10.shape == (STEPS, 10) and abs_Tx10.dtype == np.float64
  np.testing.assert_array_equal(abs_Tx10[:, 9], np.clip(act_Tx7[:, 6], -1, 1))  # gripper passes through
  assert np.abs(qpos_d[-1, :7] - np.asarray(start.data.qpos[:7])).max() > 0.05  # the arm really moved
  assert qpos_d[-1, 7] < qpos_d[9, 7] - 0.005  # and the gripper closed
  np.testing.assert_allclose(qpos_a, qpos_d, atol=1e-5)


def test_abs_env_matches_cpu_mujoco(both_runs):
  env_a, start, _, abs_Tx10, _, qpos_a = both_runs
  err = np.abs(env_a.cpu_replay(start, abs_Tx10) - qpos_a)
  assert err[:, :7].max() < 2e-3 and err[:, 7:9].max() < 5e-4, (err[:, :7].max(), err[:, 7:9].max())


def test_abs_actions_cli_adds_the_key_and_leaves_the_source(tmp_path, write_robomimic_demos, capsys):
  src = write_robomimic_demos(tmp_path / "src.hdf5", object_dim=10, seed=2)
  before = (tmp_path / "src.hdf5").read_bytes()
  assert abs_actions.main([str(src), str(tmp_path / "dst.hdf5")]) == 0
  assert "with actions_abs" in capsys.readouterr().out
  assert (tmp_path / "src.hdf5").read_bytes() == before
  ds = robomimic_hdf5.read(tmp_path / "dst.hdf5", ["robot0_eef_pos", "robot0_eef_quat"])
  got = robomimic_hdf5.read(tmp_path / "dst.hdf5", ["robot0_eef_pos"], action_key="actions_abs")
  want = abs_actions.delta_to_abs(ds.data["obs/robot0_eef_pos"], ds.data["obs/robot0_eef_quat"],
                                  ds.data["actions"])
  np.testing.assert_array_equal(got.data["actions"], want)
  np.testing.assert_allclose(want[:, :3], ds.data["obs/robot0_eef_pos"]
                             + osc.POS_SCALE * np.clip(ds.data["actions"][:, :3], -1, 1), atol=1e-6)


def test_abs_actions_cli_names_the_demo_and_key_it_lacks(tmp_path, write_robomimic_demos, capsys):
  src = write_robomimic_demos(tmp_path / "src.hdf5", object_dim=10, seed=2)
  with h5py.File(src, "r+") as f:
    del f["data/demo_1/obs/robot0_eef_quat"]
  assert abs_actions.main([str(src), str(tmp_path / "dst.hdf5")]) == 2
  err = capsys.readouterr().err
  assert "demo_1" in err and "obs/robot0_eef_quat" in err and str(src) in err
  assert [p.name for p in tmp_path.iterdir()] == ["src.hdf5"]  # no output, no temporary file left
  assert abs_actions.main([str(src), str(src)]) == 2
  assert "another file" in capsys.readouterr().err


def test_abs_variant_trains_on_actions_abs_and_evaluates_in_the_abs_env(tmp_path, write_robomimic_demos):
  default, variant = config.load("lift"), config.load("lift:abs")
  assert variant.data.action_key == "actions_abs" and variant.eval.env == "lift_abs"
  assert default.model.noise_scale == 0.0 and variant.model.noise_scale == 1.0  # goals: noise stays
  variant.model.noise_scale = 0.0
  for part in ("model", "train", "optim"):  # otherwise the default policy and recipe
    assert variant[part].to_dict() == default[part].to_dict(), part
  data = abs_actions.add_abs_actions(write_robomimic_demos(tmp_path / "d.hdf5", object_dim=10, seed=1),
                                     tmp_path / "abs.hdf5")["dst"]
  cfg = config.apply_overrides(config.load("lift:smoke"), [f"data.path={data}", "data.action_key=actions_abs",
                                                           "eval.env=lift_abs", "eval.record_episodes=0"])
  tr, _ = train.train(cfg, tmp_path / "run", progress=False)
  assert tr.info["action_dim"] == 10
  report = json.loads((tmp_path / "run" / "report.json").read_text())
  assert report["final_eval"]["episodes"] == 2 and report["final_eval"]["nonfinite"] == 0
  # the checkpoint rebuilds a 10-D policy: python -m ejax.evaluate --ckpt RUN runs it in lift_abs again
  pol, params, record = policy.load(tmp_path / "run")
  assert record["action_dim"] == 10 and record["config"]["eval"]["env"] == "lift_abs"
  assert pol.chunk(params, jnp.zeros((1, cfg.data.obs_horizon, record["obs_dim"])), jax.random.key(0)
                   ).shape[-1] == 10


@pytest.mark.parametrize("exp,seed,placed", [("can", 2, "no can in bin2"),
                                             ("square", 3, "no nut on the peg")])
def test_absolute_default_smoke_configs_train_and_evaluate_in_the_mjx_env(tmp_path, write_robomimic_demos,
                                                                          exp, seed, placed):
  """can:smoke and square:smoke are their defaults' small copies: they read the robomimic keys (object
  14-D), train on absolute actions and evaluate closed-loop in the MJX env that takes them."""
  path = abs_actions.add_abs_actions(write_robomimic_demos(tmp_path / "delta.hdf5", object_dim=14, seed=seed),
                                     tmp_path / f"{exp}.hdf5")["dst"]
  cfg = config.apply_overrides(config.load(f"{exp}:smoke"), [f"data.path={path}"])
  assert cfg.eval.env == f"{exp}_abs" and cfg.data.action_key == "actions_abs" and cfg.eval.max_steps == 8
  assert tuple(cfg.data.obs_keys)[0] == "object"
  _, state = train.train(cfg, tmp_path / "run", progress=False)
  assert int(state.step) == 10
  report = json.loads((tmp_path / "run" / "report.json").read_text())
  assert report["train_steps"] == 10
  final = report["final_eval"]
  assert final["episodes"] == 2 and final["nonfinite"] == 0
  assert final["mean_length"] == 8, placed  # after 8 random steps: ran to the limit
