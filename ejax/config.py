"""Experiments and overrides.

An experiment is a module ``experiments/<name>.py`` with ``get_config(variant="default")`` returning an
``ml_collections.ConfigDict`` and a ``VARIANTS`` tuple (every experiment has a tiny ``smoke`` variant).
The CLI names one as ``--exp NAME`` or ``--exp NAME:VARIANT`` and edits fields with
``--set a.b=value`` (a Python literal; plain text is accepted for string fields).
Every mistake raises ``ConfigError`` with the valid choices in its message.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from collections.abc import Iterable

import ml_collections

import experiments


class ConfigError(ValueError):
  pass


def available_experiments() -> list[str]:
  return sorted(m.name for m in pkgutil.iter_modules(experiments.__path__) if not m.name.startswith("_"))


def load(exp: str) -> ml_collections.ConfigDict:
  """``NAME`` or ``NAME:VARIANT`` -> its config, with ``exp`` and ``variant`` recorded in ``cfg.run``."""
  name, _, variant = exp.partition(":")
  variant = variant or "default"
  valid = available_experiments()
  if name not in valid:
    raise ConfigError(f"unknown experiment {name!r}; valid experiments: {', '.join(valid)}")
  module = importlib.import_module(f"experiments.{name}")
  variants = tuple(getattr(module, "VARIANTS", ("default",)))
  if variant not in variants:
    raise ConfigError(f"experiment {name!r} has no variant {variant!r}; "
                      f"valid variants: {', '.join(variants)}")
  cfg = module.get_config(variant)
  with cfg.unlocked():
    cfg.run.exp = name
    cfg.run.variant = variant
  return cfg


def _leaf_keys(cfg: ml_collections.ConfigDict, prefix: str = "") -> list[str]:
  keys = []
  for k, v in cfg.items():
    if isinstance(v, ml_collections.ConfigDict):
      keys += _leaf_keys(v, f"{prefix}{k}.")
    else:
      keys.append(prefix + k)
  return keys


def _parse_value(key: str, raw: str, old):
  if isinstance(old, str):
    return raw
  try:
    value = ast.literal_eval(raw)
  except (ValueError, SyntaxError):
    if old is None:
      return raw
    raise ConfigError(f"--set {key}={raw}: expected a {type(old).__name__} literal (current value {old!r})"
                      ) from None
  if old is None or isinstance(value, type(old)) and not (isinstance(value, bool) != isinstance(old, bool)):
    return value
  if isinstance(old, float) and isinstance(value, int) and not isinstance(value, bool):
    return float(value)
  if isinstance(old, tuple) and isinstance(value, list):
    return tuple(value)
  raise ConfigError(f"--set {key}={raw}: expected {type(old).__name__} (current value {old!r}), "
                    f"got {type(value).__name__}")


def apply_overrides(cfg: ml_collections.ConfigDict, overrides: Iterable[str]) -> ml_collections.ConfigDict:
  """Returns a copy of ``cfg`` with each ``a.b=value`` applied."""
  cfg = ml_collections.ConfigDict(cfg.to_dict())
  for item in overrides:
    key, sep, raw = item.partition("=")
    if not sep or not key:
      raise ConfigError(f"--set expects key=value, got {item!r}")
    *parents, leaf = key.split(".")
    node = cfg
    for depth, part in enumerate(parents):
      child = node.get(part) if isinstance(node, ml_collections.ConfigDict) else None
      if not isinstance(child, ml_collections.ConfigDict):
        scope = ".".join(parents[:depth]) or "the config"
        raise ConfigError(f"unknown config key {key!r}: no section {part!r} in {scope}; "
                          f"valid keys: {', '.join(_leaf_keys(cfg))}")
      node = child
    if leaf not in node or isinstance(node[leaf], ml_collections.ConfigDict):
      raise ConfigError(f"unknown config key {key!r}; valid keys: {', '.join(_leaf_keys(cfg))}")
    node[leaf] = _parse_value(key, raw, node[leaf])
  return cfg


def diff(a: ml_collections.ConfigDict, b: ml_collections.ConfigDict) -> list[str]:
  """Leaf keys whose values differ (for refusing a resume under a different config)."""
  fa, fb = _flatten(a.to_dict()), _flatten(b.to_dict())
  return sorted(k for k in set(fa) | set(fb) if _norm(fa.get(k)) != _norm(fb.get(k)))


def _flatten(d: dict, prefix: str = "") -> dict:
  out = {}
  for k, v in d.items():
    if isinstance(v, dict):
      out.update(_flatten(v, f"{prefix}{k}."))
    else:
      out[prefix + k] = v
  return out


def _norm(v):
  """Tuples (at any depth) as lists: a config read back from JSON holds lists."""
  return [_norm(x) for x in v] if isinstance(v, (tuple, list)) else v
