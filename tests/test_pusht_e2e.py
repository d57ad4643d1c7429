"""PushT end to end on CPU: train on the real demonstrations, evaluate through the same compiled rollout,
beat random actions, and leave a readable run directory (report, plot, videos, MCAP)."""

import csv
import dataclasses
import json

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import PIL.Image
import pytest
from conftest import OPTIMISED, benchmark_script
from mcap.reader import make_reader

from ejax import config, evaluate, policy, report, serve, train, train_eval
from ejax.model import policy_net
from envs.pusht import geometry

EPISODES, MAX_STEPS = 64, 200  # the 64 episodes


@pytest.fixture(scope="module")
def trained(pusht_zarr, tmp_path_factory):
  workdir = tmp_path_factory.mktemp("pusht_e2e")
  cfg = config.apply_overrides(config.load("pusht:smoke"), [
      f"data.path={pusht_zarr}", "data.max_train_episodes=20", "train.num_steps=600", "train.batch_size=64",
      "train.ckpt_every=600", "train.log_every=300", "train.val_every=300", "optim.lr=1e-3",
      "model.width=64", "model.depth=2", "model.head_width=128", "model.head_depth=2",
      f"eval.num_envs={EPISODES}", f"eval.max_steps={MAX_STEPS}", "eval.record_episodes=2"])
  # the 600 steps run ~2x faster optimised than at the suite's fast-compile flags (64 vs 119 s on 2 cores)
  tr, state = train.train(cfg, workdir, progress=False, compiler_options=OPTIMISED)
  return cfg, tr, state, workdir


@pytest.mark.slow
def test_trained_policy_beats_random_actions(trained):
  cfg, tr, _, workdir = trained
  report = json.loads((workdir / "report.json").read_text())
  final = report["final_eval"]
  assert final["episodes"] == EPISODES and final["nonfinite"] == 0
  env = evaluate.make_env(cfg)
  obs_fn = train_eval.RunEvaluator(cfg, tr.stats, 2, workdir / "tmp").policy.obs_vector
  rollout = evaluate.make_rollout(env, evaluate.random_act_fn(0.0, 512.0, cfg.data.n_action_steps), obs_fn,
                                  cfg.data.obs_horizon, cfg.data.n_action_steps, MAX_STEPS)
  init = jnp.asarray(evaluate.initial_states(EPISODES, cfg.eval.seed_start))
  random_results, _ = jax.jit(rollout, compiler_options=env.compiler_options)(None, init, jax.random.key(0))
  random_score = evaluate.summarize(jax.device_get(random_results))["score"]
  assert final["score"] > random_score + 0.02, (final["score"], random_score)


@pytest.mark.slow
def test_run_directory_holds_report_plot_videos_and_mcap(trained):
  _, _, _, workdir = trained
  report = json.loads((workdir / "report.json").read_text())
  md = (workdir / "report.md").read_text()
  assert "final score" in md
  assert "| training episodes | 20 + pusht_mirror copies = 40 |" in md  # the fixture's 20, mirrored (default)
  assert cv2.imread(str(workdir / "learning_curve.png")) is not None
  # the figure states its card, batch size, commit and command (under the plot, and whole in its metadata)
  caption = PIL.Image.open(workdir / "learning_curve.png").text["Description"].splitlines()
  assert caption == [f"{report['exp']} | {report['device']} | batch {report['batch_size']} | commit "
                     f"{report['commit']}", report["command"]]
  for k in range(2):
    video = cv2.VideoCapture(str(workdir / "videos" / f"episode_{k}.mp4"))
    frames = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = video.read()
    assert ok and frame.shape == (256, 256, 3)
    assert 2 <= frames <= MAX_STEPS + 1
  with open(workdir / "episodes.mcap", "rb") as f:
    reader = make_reader(f)
    topics = {}
    for _, channel, message in reader.iter_messages():
      msg = json.loads(message.data)
      topics.setdefault(channel.topic, []).append(msg)
  assert set(topics) == {"/episode_0", "/episode_1"}
  for msgs in topics.values():
    assert [m["step"] for m in msgs] == list(range(len(msgs)))
    assert len(msgs[0]["state"]) == 5 and len(msgs[0]["action"]) == 2
  assert report["params"] > 0 and report["train_steps"] == 600


@pytest.mark.slow
def test_evaluation_is_reproducible_and_episodes_differ(trained):
  cfg, tr, state, workdir = trained
  ev = train_eval.RunEvaluator(cfg, tr.stats, 2, workdir / "again")
  params = train.eval_params(cfg, state)
  _, a, trace_a, _ = ev.run(params, 16, cfg.eval.seed_start, record=16)
  _, b, trace_b, _ = ev.run(params, 16, cfg.eval.seed_start, record=16)
  for name in a:
    np.testing.assert_array_equal(a[name], b[name])
  np.testing.assert_array_equal(trace_a["state"], trace_b["state"])
  init = evaluate.initial_states(16, cfg.eval.seed_start)
  assert len(np.unique(init, axis=0)) == 16
  final_block_16x3 = trace_a["state"][-1][:, 2:]  # (agent x, y, block x, y, angle) after the last step
  assert len(np.unique(final_block_16x3, axis=0)) == 16  # every episode ran from its own start


def test_missing_dataset_explains_how_to_get_it(tmp_path, capsys):
  missing = tmp_path / "nowhere.zarr"
  argv = ["--exp", "pusht:smoke", "--set", f"data.path={missing}", "--workdir", str(tmp_path)]
  assert train.main(argv) == 2
  err = capsys.readouterr().err
  assert str(missing) in err and "python -m ejax.data.download pusht" in err


@pytest.mark.slow
def test_evaluate_cli_sweeps_checkpoints_and_noise_scales_in_one_graph(trained, capsys, tmp_path):
  """One compiled graph (~20 s each here): 2 checkpoints x 2 noise scales, each the medoid of 4 chunks
  re-planned every 4 steps, and every episode of the first variant recorded for the diagnosis
  (ejax.diagnose). Which (K, Ta) graphs a sweep builds, and the config's own K and Ta without the flags, is
  test_evaluate_cli_builds_one_graph_per_samples_and_action_steps's."""
  _, _, _, workdir = trained
  out, diag = tmp_path / "sweep.json", tmp_path / "diag"
  argv = ["--ckpt", str(workdir), "--ckpt", str(workdir), "--episodes", "8", "--noise-scale", "0", "1",
          "--samples", "4", "--action-steps", "4", "--out", str(out), "--diagnose", str(diag),
          "--videos", "2"]
  assert evaluate.main(argv) == 0
  rows = json.loads(out.read_text())["rows"]
  assert [(r["ckpt"], r["noise_scale"]) for r in rows] == [(str(workdir), 0.0), (str(workdir), 1.0)] * 2
  assert {(r["inference_samples"], r["action_steps"], r["episodes"]) for r in rows} == {(4, 4, 8)}
  assert rows[0]["max_reward"] == rows[2]["max_reward"]  # same checkpoint, same scale, same episodes
  assert rows[0]["max_reward"] != rows[1]["max_reward"]  # the noise scale reaches each variant's head
  assert "4 variant(s) x 8 episodes in one graph" in capsys.readouterr().out
  with open(diag / "episodes.csv") as f:
    table = list(csv.DictReader(f))
  assert [int(r["seed"]) for r in table] == list(range(100000, 100008))
  np.testing.assert_allclose([float(r["block_x"]) for r in table], evaluate.initial_states(8)[:, 2])
  mr = np.array([float(r["max_reward"]) for r in table])
  assert mr.mean() == pytest.approx(rows[0]["max_reward"]["mean"], abs=1e-5)  # the first variant's episodes
  summary = json.loads((diag / "diagnosis.json").read_text())
  assert sum(summary["bands"].values()) == 8
  assert [w["episode"] for w in summary["worst"]] == list(np.argsort(mr, kind="stable"))  # all 8 listed
  assert len(summary["videos"]) == 2
  assert cv2.imread(str(diag / "starts.png")) is not None
  for w, name in zip(summary["worst"], summary["videos"]):
    frames = int(cv2.VideoCapture(str(diag / name)).get(cv2.CAP_PROP_FRAME_COUNT))
    assert frames == int(float(table[w["episode"]]["length"])) + 1  # that episode: its start, then each step
  with pytest.raises(SystemExit):
    evaluate.main(["--ckpt", str(workdir), "--samples", "0"])
  assert evaluate.main(["--ckpt", str(workdir), "--action-steps", "16"]) == 2  # > H - To + 1 = 15
  assert "at most 15 actions" in capsys.readouterr().err
  assert evaluate.main(["--ckpt", str(tmp_path / "none")]) == 2


def test_evaluate_cli_builds_one_graph_per_samples_and_action_steps(trained, monkeypatch, tmp_path):
  """The sweep's plan without compiling it: each (K, Ta) pair is one evaluate_params call (one graph) whose
  policy draws K chunks and executes Ta actions, and every checkpoint x noise scale is a variant in each;
  without --noise-scale, the checkpoint's own (its config's model.noise_scale)."""
  _, _, _, workdir = trained
  graphs, scales, replans = [], [], []

  def fake_evaluate_params(pol, env, params_stack, num_episodes, key, max_steps, seed_start,
                           noise_scale_K=None, record=0, replan_noise="fresh"):
    graphs.append((pol.inference_samples, pol.n_action_steps, len(noise_scale_K), num_episodes))
    replans.append(replan_noise)
    scales.append(list(noise_scale_K))
    assert max_steps == env.max_steps == 7  # --max-steps reaches the rollout and the env's truncation
    ones = np.ones(num_episodes, np.float32)
    res = {"max_reward": ones * len(graphs) / 10, "success": ones * 0, "final_coverage": ones * 0,
           "length": ones * max_steps, "nonfinite": ones * 0}
    return [res] * len(noise_scale_K), {}, {"compile_s": 0.0, "run_s": 0.0}

  monkeypatch.setattr(evaluate, "evaluate_params", fake_evaluate_params)
  out = tmp_path / "plan.json"
  assert evaluate.main(["--ckpt", str(workdir), "--episodes", "3", "--noise-scale", "0.5", "1",
                        "--samples", "1", "4", "--action-steps", "4", "8", "--max-steps", "7",
                        "--out", str(out)]) == 0
  assert graphs == [(1, 4, 2, 3), (1, 8, 2, 3), (4, 4, 2, 3), (4, 8, 2, 3)]
  assert replans == ["fresh"] * 4  # the default: new noise at every re-plan
  assert evaluate.main(["--ckpt", str(workdir), "--episodes", "3", "--max-steps", "7", "--replan-noise",
                        "fresh", "held", "--out", str(tmp_path / "held.json")]) == 0
  assert replans[4:] == ["fresh", "held"] and graphs[4:] == [(1, 8, 1, 3)] * 2  # a graph each
  held_rows = json.loads((tmp_path / "held.json").read_text())["rows"]
  assert [r["replan_noise"] for r in held_rows] == ["fresh", "held"]
  del graphs[4:], replans[4:]
  with pytest.raises(SystemExit):
    evaluate.main(["--ckpt", str(workdir), "--replan-noise", "once"])
  summary = json.loads(out.read_text())
  assert summary["device"] == report.device_name() and summary["commit"] == report.git_commit()
  assert summary["command"].startswith(f"python -m ejax.evaluate --ckpt {workdir} --episodes 3")
  rows = summary["rows"]
  assert [(r["inference_samples"], r["action_steps"], r["noise_scale"]) for r in rows] == [
      (k, ta, s) for k in (1, 4) for ta in (4, 8) for s in (0.5, 1.0)]
  assert [r["max_reward"]["mean"] for r in rows[::2]] == pytest.approx([0.1, 0.2, 0.3, 0.4])  # graph order
  assert {r["max_steps"] for r in rows} == {7}
  assert scales[0] == [0.5, 1.0]
  real_load = evaluate.policy_lib.load

  def load_set_to(scale):
    def load(*args, **kwargs):
      pol, params, record = real_load(*args, **kwargs)
      return dataclasses.replace(pol, noise_scale=scale), params, record
    return load

  for scale in (1.0, 0.3):  # the fixture's run has the default; a run trained with --set model.noise_scale
    monkeypatch.setattr(evaluate.policy_lib, "load", load_set_to(scale))
    assert evaluate.main(["--ckpt", str(workdir), "--episodes", "3", "--max-steps", "7"]) == 0
    assert scales[-1] == [scale]
    assert graphs[-1][:2] == (1, 8)  # without --samples / --action-steps: the config's K and Ta
  with pytest.raises(SystemExit):
    evaluate.main(["--ckpt", str(workdir), "--max-steps", "0"])


def test_noise_per_chunk_evaluation_shares_one_draw_per_chunk(trained, monkeypatch):
  """benchmarks/eval_noise_per_chunk.py: ejax.evaluate with the checkpoint's head drawing one noise per chunk
  (a per-step-trained run), and ejax.evaluate's own loading left as it was afterwards."""
  _, _, _, workdir = trained
  script = benchmark_script("eval_noise_per_chunk")
  seen = []

  def fake_evaluate_params(pol, env, params_stack, num_episodes, key, max_steps, seed_start,
                           noise_scale_K=None, record=0, replan_noise="fresh"):
    seen.append(policy_net.draw_noise(pol.net, jax.random.key(0), 1, 3, pol.noise_dist).shape)
    ones = np.ones(num_episodes, np.float32)
    res = {k: ones for k in ("max_reward", "success", "final_coverage", "length")} | {"nonfinite": ones * 0}
    return [res] * len(noise_scale_K), {}, {"compile_s": 0.0, "run_s": 0.0}

  monkeypatch.setattr(evaluate, "evaluate_params", fake_evaluate_params)
  real_load = evaluate.policy_lib.load
  assert script.main(["--ckpt", str(workdir), "--episodes", "3", "--max-steps", "7"]) == 0
  assert evaluate.main(["--ckpt", str(workdir), "--episodes", "3", "--max-steps", "7"]) == 0
  pol = policy.load(workdir)[0]
  assert seen == [(1, 3, 1, pol.net.noise_dim), (1, 3, pol.horizon, pol.net.noise_dim)]
  assert evaluate.policy_lib.load is real_load


def test_a_checkpoint_served_for_a_control_loop(trained):
  """README's robot path: policy.load(run) -> serve.compile_actor -> actor.act, env units in and out, the
  same chunk as the policy's own sampler with the actor's key schedule."""
  _, _, _, workdir = trained
  pol, params, _ = policy.load(workdir)
  agent_x, agent_y, *block_pose = evaluate.initial_states(1, 100000)[0]  # test seed 100000's reset state
  obs_O = jnp.concatenate([geometry.keypoints(jnp.asarray(block_pose)).reshape(-1),
                           jnp.asarray([agent_x, agent_y])])          # DP's 9 keypoints + agent position
  obs_1x2xO = jnp.broadcast_to(obs_O, (1, pol.obs_horizon, 20))
  actor = serve.compile_actor(pol, params, jax.random.key(5), obs_1x2xO, weights="const")
  chunk, actor = actor.act(np.asarray(obs_1x2xO))  # from host memory, as a robot's loop hands it over
  want = pol.sample_chunk(params, obs_1x2xO, jax.random.split(jax.random.key(5))[1])[0]
  np.testing.assert_allclose(chunk, want, atol=2e-3)
  # env units (px), not the normalised [-1, 1]: the smoke policy's chunk spans tens of px (an untrained head
  # may step past the 512 px workspace)
  assert chunk.shape == (1, pol.horizon, 2) and np.ptp(chunk) > 20 and np.all(np.abs(chunk - 256) < 768)
  assert pol.executed(chunk).shape == (1, pol.n_action_steps, 2)
