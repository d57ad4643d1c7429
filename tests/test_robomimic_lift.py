"""Robomimic Lift on MJX: physics parity with CPU MuJoCo, OSC tracking, observation keys, the generated
HDF5 read back by the Robomimic reader, and the lift:smoke experiment end to end (CPU, tiny batches)."""

import inspect
import json

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mcap.reader import make_reader

from ejax import config, train
from ejax.data import abs_actions, generate, robomimic_hdf5
from envs import registry
from envs.robomimic import lift, osc


@pytest.fixture(scope="module")
def env():
  return lift.Lift(max_steps=50)


def test_registry_makes_lift_and_names_known_tasks():
  assert isinstance(registry.make("lift", max_steps=7), lift.Lift)
  with pytest.raises(KeyError, match="known: .*'lift'"):
    registry.make("lfit")


def test_axis_angle_round_trip_and_goal_scaling():
  aa_3 = jnp.array([0.2, -0.1, 0.3])
  np.testing.assert_allclose(osc.mat_to_axisangle(osc.axisangle_to_mat(aa_3)), aa_3, atol=1e-5)
  r = osc.axisangle_to_mat(aa_3)
  np.testing.assert_allclose(osc.quat_wxyz_to_mat(osc.mat_to_quat_wxyz(r)), r, atol=1e-5)
  pos_3, mat_3x3 = osc.set_goal(jnp.zeros(3), jnp.eye(3), jnp.array([1.0, -2.0, 0.5, 0.0, 0.0, 1.0]))
  np.testing.assert_allclose(pos_3, [0.05, -0.05, 0.025], atol=1e-6)  # scaled by 0.05, clipped to [-1, 1]
  np.testing.assert_allclose(mat_3x3, osc.axisangle_to_mat(jnp.array([0.0, 0.0, 0.5])), atol=1e-6)
  np.testing.assert_allclose(osc.orientation_error(r, jnp.eye(3)), aa_3, atol=2e-2)  # small-angle


def _osc_args(jac_6x7, mass_7x7):
  """osc.torques' arguments: a 1 cm position error, no rotation error, the given Jacobian and mass."""
  return (jnp.array([0.01, 0.0, 0.0]), jnp.eye(3), jnp.zeros(3), jnp.eye(3), jac_6x7, jnp.zeros(7),
          jnp.full(7, 0.1), mass_7x7, jnp.zeros(7), jnp.full(7, 0.2))


def test_osc_torques_stay_finite_at_a_singular_pose_and_equal_the_inverse_elsewhere():
  """robosuite takes the task-space inertia by pseudo-inverse; a plain float32 inverse returns NaN torques
  at a singular pose (a learned Square policy reached one: RESULTS.md), and elsewhere they agree."""
  rng = np.random.default_rng(0)
  jac_6x7 = rng.normal(size=(6, 7))
  a_7x7 = rng.normal(size=(7, 7))
  mass_7x7 = jnp.asarray(a_7x7 @ a_7x7.T + 7 * np.eye(7), jnp.float32)  # SPD
  mass_inv = jnp.linalg.inv(mass_7x7)
  jac = jnp.asarray(jac_6x7, jnp.float32)
  lam_inv_6x6 = jac @ mass_inv @ jac.T
  np.testing.assert_allclose(osc.task_inertia(lam_inv_6x6), jnp.linalg.inv(lam_inv_6x6), rtol=1e-3, atol=1e-4)
  singular = jac_6x7.copy()
  singular[5] = singular[3]  # two equal angular rows: the Jacobian has rank 5
  jac = jnp.asarray(singular, jnp.float32)
  tau_7 = np.asarray(osc.torques(*_osc_args(jac, mass_7x7)))
  assert np.isfinite(tau_7).all() and np.abs(tau_7).max() < 1e3, tau_7
  lam_inv_6x6 = np.asarray(jac @ mass_inv @ jac.T, np.float64)
  pinv_6x6 = np.asarray(osc.task_inertia(jnp.asarray(lam_inv_6x6, jnp.float32)), np.float64)
  np.testing.assert_allclose(pinv_6x6 @ lam_inv_6x6 @ pinv_6x6, pinv_6x6, atol=1e-3)  # Moore-Penrose
  np.testing.assert_allclose(lam_inv_6x6 @ pinv_6x6 @ lam_inv_6x6, lam_inv_6x6, atol=1e-4)


@pytest.fixture(scope="module")
def tracked(env):
  """From the initial pose, steer toward a target pose offset by (3, -2, -4) cm and 0.3 rad about z with
  robomimic delta actions (a = error / output_max each step) for 30 steps (1.5 s). The reset runs inside
  the compiled call (as experts.trace): un-jitted, op by op, it cost more than the compile."""

  def run(init):
    state = env.reset_to(init)
    pos0_3, mat0_3x3 = env.eef_pose(state.data)
    target_3 = pos0_3 + jnp.array([0.03, -0.02, -0.04])
    target_mat = osc.axisangle_to_mat(jnp.array([0.0, 0.0, 0.3])) @ mat0_3x3

    def body(state, _):
      pos_3, mat_3x3 = env.eef_pose(state.data)
      rot_3 = osc.mat_to_axisangle(target_mat @ mat_3x3.T)
      a_7 = jnp.concatenate([(target_3 - pos_3) / osc.POS_SCALE, rot_3 / osc.ROT_SCALE, jnp.ones(1)])
      state = env.step(state, a_7)
      return state, (env.eef_pose(state.data)[0], state.obs, a_7, state.data.qpos)

    final, trace = jax.lax.scan(body, state, None, length=30)
    return state, final, target_3, target_mat, trace

  out = jax.jit(run, compiler_options=env.compiler_options)(jnp.zeros(7 + lift.Lift.INIT_DIM))
  state, final, target_3, target_mat, (pos_Tx3, obs, act_Tx7, qpos_TxQ) = out
  return state, final, target_3, target_mat, pos_Tx3, obs, act_Tx7, qpos_TxQ


def test_mjx_matches_cpu_mujoco_under_the_controller(env, tracked):
  """The MJX run's 30 actions replayed on CPU MuJoCo (float64, C collision and solver) with the same
  controller: arm, fingers and the cube resting on the table stay within a millimetre / milliradian."""
  start, _, _, _, _, _, act_Tx7, qpos_TxQ = tracked
  err = np.abs(env.cpu_replay(start, act_Tx7) - np.asarray(qpos_TxQ))
  assert np.abs(np.asarray(qpos_TxQ[-1] - start.data.qpos))[:7].max() > 0.05  # the arm really moved
  assert err[:, :7].max() < 2e-3, err[:, :7].max()         # arm joints, rad
  assert err[:, 7:9].max() < 5e-4, err[:, 7:9].max()       # fingers, m
  assert err[:, lift.CUBE_QPOS][:, :3].max() < 5e-4        # cube position, m


def test_osc_reaches_a_commanded_delta_pose(env, tracked):
  start, final, target_3, target_mat, pos_Tx3, *_ = tracked
  pos_3, mat_3x3 = env.eef_pose(final.data)
  assert float(jnp.linalg.norm(pos_3 - target_3)) < 0.004
  assert float(jnp.linalg.norm(osc.mat_to_axisangle(target_mat @ mat_3x3.T))) < 0.03
  first_step = float(jnp.linalg.norm(pos_Tx3[0] - env.eef_pose(start.data)[0]))
  assert 0.002 < first_step < 0.03  # critically damped: part of the way in one 50 ms step, no jump


def test_observations_use_robomimic_keys(env, tracked):
  start, final, _, _, _, obs, _, _ = tracked
  for key, shape in env.observation_shapes.items():
    assert start.obs[key].shape == shape, key
  np.testing.assert_allclose(jnp.linalg.norm(start.obs["robot0_eef_quat"]), 1.0, atol=1e-5)
  np.testing.assert_allclose(start.obs["robot0_gripper_qpos"], [0.02, -0.02], atol=1e-4)
  cube = start.obs["object"]
  np.testing.assert_allclose(cube[7:], start.obs["robot0_eef_pos"] - cube[:3], atol=1e-6)
  assert obs["robot0_gripper_qpos"][-1, 0] < 0.005  # gripper command +1 closed the empty gripper
  assert int(final.info["steps"]) == 30 and not bool(final.done)


def _fake_trace(n_steps=6, num=3):
  rng = np.random.default_rng(0)
  obs = {"object": rng.normal(size=(n_steps, num, 10)).astype(np.float32),
         "robot0_eef_pos": rng.normal(size=(n_steps, num, 3)).astype(np.float32),
         "robot0_eef_quat": rng.normal(size=(n_steps, num, 4)).astype(np.float32)}
  return {"obs": obs, "actions": rng.uniform(-1, 1, (n_steps, num, 7)).astype(np.float32),
          "states": rng.normal(size=(n_steps, num, 32)).astype(np.float32),
          "rewards": np.zeros((n_steps, num), np.float32)}


def test_generated_demos_are_cut_at_success_and_read_back(tmp_path, env):
  trace = _fake_trace()
  ds, kept = generate.successful_episodes(trace, np.array([1.0, 0.0, 1.0]), np.array([4, 6, 5]), num=5)
  assert list(kept) == [0, 2] and list(ds.lengths) == [4, 5]
  path = robomimic_hdf5.write(tmp_path / "lift.hdf5", ds, env_args=generate.env_args("lift", env),
                              masks=generate.split_masks(2, seed=0))
  back = robomimic_hdf5.read(path, ["object", "robot0_eef_pos"], filter_key="mask/train",
                             optional=["states", "rewards", "dones"])
  assert back.meta["env_args"]["env_name"] == "Lift" and back.meta["masks"] == ["train", "valid"]
  assert back.meta["env_args"]["env_kwargs"]["controller_configs"]["kp"] == 150
  full = robomimic_hdf5.read(path, ["object"], optional=["dones"])
  np.testing.assert_array_equal(full.episode(1)["actions"], trace["actions"][:5, 2])
  # beside the deltas, the goal pose each one set (ejax.data.abs_actions), for the `abs` variants
  absolute = robomimic_hdf5.read(path, ["robot0_eef_pos"], action_key="actions_abs")
  np.testing.assert_allclose(absolute.episode(1)["actions"], abs_actions.delta_to_abs(
      trace["obs"]["robot0_eef_pos"][:5, 2], trace["obs"]["robot0_eef_quat"][:5, 2], trace["actions"][:5, 2]),
      atol=1e-6)
  assert full.episode(0)["dones"].tolist() == [0, 0, 0, 1]
  assert back.num_episodes == 1
  assert back.meta["env_args"]["ejax_generate"] == {"post_success_steps": 10}


def test_training_on_a_file_cut_at_the_success_warns(tmp_path, env, capsys, monkeypatch):
  """generate records how far past the first success its demos run; a file made before that record existed
  (an ejax_env, no ejax_generate) trains with a warning saying how to make it again; robomimic's own files
  (no ejax_env) and new ones train silently."""
  from ejax.data import lowdim
  ds, _ = generate.successful_episodes(_fake_trace(), np.array([1.0, 0.0, 1.0]), np.array([4, 6, 5]), num=5)
  monkeypatch.setattr(generate, "generate", lambda *a, **k: (ds, env, {"post_success": k["post_success"]}))
  assert generate.main(["--task", "lift", "--num", "2", "--post-success-steps", "3",
                        "--out", str(tmp_path / "new.hdf5")]) == 0
  new = robomimic_hdf5.read(tmp_path / "new.hdf5", ["object"]).meta["env_args"]
  assert new["ejax_generate"] == {"post_success_steps": 3}
  old = {k: v for k, v in new.items() if k != "ejax_generate"}
  capsys.readouterr()
  assert not lowdim.warn_if_cut_at_success("new.hdf5", new)
  assert not lowdim.warn_if_cut_at_success("real.hdf5", {"env_name": "Lift", "env_kwargs": {}})
  assert not lowdim.warn_if_cut_at_success("none.hdf5", None) and capsys.readouterr().err == ""
  assert lowdim.warn_if_cut_at_success("old.hdf5", old)
  assert "old.hdf5" in (err := capsys.readouterr().err) and "python -m ejax.data.generate --task lift" in err
  robomimic_hdf5.write(tmp_path / "old.hdf5", ds, env_args=old, masks=generate.split_masks(2, seed=0))
  data_cfg = config.load("lift:smoke").data
  with data_cfg.unlocked():
    data_cfg.path, data_cfg.obs_keys, data_cfg.filter_key = str(tmp_path / "old.hdf5"), ("object",), ""
  lowdim.read(data_cfg)
  assert "was generated before" in capsys.readouterr().err  # the training reader says it


def test_generate_cli_rejects_unknown_task(tmp_path, capsys):
  assert generate.main(["--task", "nope", "--num", "1", "--out", str(tmp_path / "x.hdf5")]) == 2
  assert "known: [" in (err := capsys.readouterr().err) and "'lift'" in err


def test_lift_smoke_config_trains_and_evaluates_in_the_mjx_env(tmp_path, write_robomimic_demos, env):
  data = write_robomimic_demos(tmp_path / "lift.hdf5", object_dim=10, seed=1)
  cfg = config.apply_overrides(config.load("lift:smoke"), [f"data.path={data}", "eval.record_episodes=1"])
  _, state = train.train(cfg, tmp_path / "run", progress=False)
  report = json.loads((tmp_path / "run" / "report.json").read_text())
  final = report["final_eval"]
  assert final["episodes"] == 2 and final["nonfinite"] == 0
  assert final["mean_length"] == 8  # nothing lifted by a random policy in 8 steps: ran to the limit
  assert int(state.step) == 10
  # the recorded episode: qpos and the 7-D action per 20 Hz step in the MCAP, the scene drawn in the video
  with open(tmp_path / "run" / "episodes.mcap", "rb") as f:
    msgs = [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(f).iter_messages()]
  assert [m["step"] for _, m in msgs] == list(range(8)) and msgs[1][0] - msgs[0][0] == 50_000_000
  assert len(msgs[0][1]["state"]) == env.mj_model.nq and len(msgs[0][1]["action"]) == 7
  if env.renders:  # an offscreen EGL context (GPU, or Mesa's software one)
    video = cv2.VideoCapture(str(tmp_path / "run" / "videos" / "episode_0.mp4"))
    ok, frame = video.read()
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 9 and ok and frame.shape == (256, 256, 3)
    assert frame.std() > 10  # a scene, not a blank frame


def test_missing_lift_data_says_how_to_generate_it(tmp_path, capsys):
  missing = tmp_path / "none.hdf5"
  assert train.main(["--exp", "lift:smoke", "--set", f"data.path={missing}", "--workdir", str(tmp_path)]) == 2
  assert "python -m ejax.data.generate --task lift" in capsys.readouterr().err


def test_post_success_steps_keep_the_expert_going_after_its_first_success():
  """--post-success-steps K: each demo runs on K steps past its first success, the same episode up to
  there, the expert still holding the cube up after it; the summary's success length stays the first
  success's. K = 0 cuts at the success; the default is 10, on the command line and in generate()."""
  ds0, _, s0 = generate.generate("lift", 3, 4, seed=0, max_steps=80, post_success=0)
  ds5, _, s5 = generate.generate("lift", 3, 4, seed=0, max_steps=80, post_success=5)
  assert generate._jitted_rollout("lift", 80)[1]._cache_size() == 1  # both counts ran one compiled graph
  assert s0["successes"] == s5["successes"] >= 3 and s5["post_success_steps"] == 5
  assert s5["mean_success_length"] == s0["mean_success_length"]
  assert list(ds5.lengths) == [n + 5 for n in ds0.lengths]
  for i in range(ds0.num_episodes):
    cut, longer = ds0.episode(i), ds5.episode(i)
    n = len(cut["actions"])
    np.testing.assert_allclose(longer["actions"][:n], cut["actions"], atol=1e-5)
    np.testing.assert_allclose(longer["obs/object"][:n], cut["obs/object"], atol=1e-5)
    assert cut["rewards"][-1] == 1 and np.all(longer["rewards"][n - 1:] == 1)  # lifted, and still up
    assert longer["dones"].tolist() == [0] * (n + 4) + [1]
  assert generate.main(["--task", "lift", "--num", "1", "--post-success-steps", "-1", "--out", "x.hdf5"]) == 2
  assert generate.parse_args(["--task", "lift", "--num", "1", "--out", "x.hdf5"]).post_success_steps == 10
  assert inspect.signature(generate.generate).parameters["post_success"].default == 10
