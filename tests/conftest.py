"""Shared fixtures. Tests that need ../shared data skip without it, except under CI (CI=true)."""

from __future__ import annotations

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_PUSHT = REPO.parent / "shared" / "data" / "pusht" / "pusht_cchi_v7_replay.zarr"


def _need(path: pathlib.Path, what: str) -> pathlib.Path:
  if path.exists():
    return path
  msg = f"{what} not found at {path} (set EJAX_PUSHT_ZARR)"
  if os.environ.get("CI", "").lower() == "true":
    pytest.fail(msg + " -- under CI the shared data must be present")
  pytest.skip(msg)


@pytest.fixture(scope="session")
def pusht_zarr() -> pathlib.Path:
  return _need(pathlib.Path(os.environ.get("EJAX_PUSHT_ZARR", DEFAULT_PUSHT)), "PushT zarr")
