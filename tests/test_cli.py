"""`python -m ejax.train`: the documented errors, each with the valid choices in its message."""

import os
import subprocess
import sys

import pytest

from ejax import config, train


@pytest.mark.parametrize("argv, message", [
    (["--exp", "nosuch"], "valid experiments: bimodal"),
    (["--exp", "bimodal:huge"], "valid variants: default, smoke"),
    (["--exp", "bimodal:smoke", "--set", "model.widht=3"], "valid keys:"),
    (["--exp", "bimodal:smoke", "--set", "modle.width=3"], "no section 'modle'"),
    (["--exp", "bimodal:smoke", "--set", "model.width=wide"], "expected a int literal"),
    (["--exp", "bimodal:smoke", "--set", "model.width=3.5"], "expected int"),
    (["--exp", "bimodal:smoke", "--set", "model.width"], "key=value"),
])
def test_cli_errors(argv, message, capsys, tmp_path):
  assert train.main(argv + ["--workdir", str(tmp_path)]) == 2
  err = capsys.readouterr().err
  assert message in err, err


def test_overrides_types():
  cfg = config.apply_overrides(config.load("pusht:smoke"), [
      "optim.lr=1", "data.obs_keys=['keypoint']", "model.attention=causal", "ema.enabled=False"])
  assert cfg.optim.lr == 1.0 and isinstance(cfg.optim.lr, float)
  assert cfg.data.obs_keys == ("keypoint",)
  assert cfg.model.attention == "causal" and cfg.ema.enabled is False
  with pytest.raises(config.ConfigError, match="expected bool"):
    config.apply_overrides(cfg, ["ema.enabled=1"])


def test_every_experiment_has_a_smoke_variant():
  for name in config.available_experiments():
    cfg = config.load(f"{name}:smoke")
    assert cfg.run.exp == name


def test_module_entry_point_runs(tmp_path):
  out = subprocess.run([sys.executable, "-m", "ejax.train", "--exp", "bimodal:smoke", "--no-progress",
                        "--workdir", str(tmp_path)], capture_output=True, text=True, timeout=300)
  assert out.returncode == 0, out.stderr
  assert (tmp_path / "metrics.jsonl").exists() and any((tmp_path / "tb").iterdir())
  bad = subprocess.run([sys.executable, "-m", "ejax.train", "--exp", "nosuch"], capture_output=True,
                       text=True)
  assert bad.returncode == 2 and "valid experiments" in bad.stderr


def test_evaluate_deterministic_adds_the_xla_flag_once_before_the_backend_starts(tmp_path):
  """``python -m ejax.evaluate --deterministic``: the flag reaches XLA_FLAGS beside the user's own, once,
  XLA accepts it (an array is made afterwards), and once a backend runs it raises instead of doing nothing."""
  from ejax import evaluate
  code = ("import os; from ejax import evaluate; evaluate.use_deterministic_kernels(); "
          "evaluate.use_deterministic_kernels(); import jax.numpy as jnp; "
          "assert float(jnp.ones(3).sum()) == 3; print(os.environ['XLA_FLAGS'])")
  env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=1"}
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
  assert out.stdout.splitlines()[-1].split() == ["--xla_force_host_platform_device_count=1",
                                                 evaluate.DETERMINISTIC_FLAG]
  import jax.numpy as jnp
  jnp.zeros(1).block_until_ready()  # this process's backend is running
  with pytest.raises(RuntimeError, match="before JAX starts a backend"):
    evaluate.use_deterministic_kernels()
  assert evaluate.parse_args(["--ckpt", "r", "--deterministic"]).deterministic
  with pytest.raises(RuntimeError, match="before JAX starts a backend"):  # ejax.train's flag: the same helper
    train.main(["--exp", "bimodal:smoke", "--deterministic", "--workdir", str(tmp_path)])
