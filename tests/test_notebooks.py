"""Every notebook in notebooks/ runs top to bottom headless, at the smoke size, in a fresh python3 kernel;
a failing cell fails the test (nbclient raises CellExecutionError with the cell and its traceback)."""

import pathlib

import pytest

from ejax import notebooks

REPO = pathlib.Path(__file__).resolve().parents[1]
EXPECTED = {"ablation_alpha", "ablation_width", "ablation_adaln_noise", "multimodality"}
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
# Smoke numbers mean nothing, so the kernel's XLA skips its slow optimisations: compiling is most of the
# smoke run's time (the PushT env alone is ~25 s per evaluation graph on this CPU).
FAST_COMPILE = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"


def test_the_issue_s_notebooks_are_there():
  assert {p.stem for p in NOTEBOOKS} >= EXPECTED


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_headless_at_smoke_size(path, pusht_zarr, monkeypatch):
  monkeypatch.setenv("EJAX_NOTEBOOK_SIZE", "smoke")
  monkeypatch.setenv("EJAX_PUSHT_ZARR", str(pusht_zarr))
  monkeypatch.setenv("XLA_FLAGS", FAST_COMPILE)
  nb, _ = notebooks.execute(path)
  code = [c for c in nb.cells if c.cell_type == "code"]
  assert code and all(c.execution_count for c in code)
  outputs = [o for c in code for o in c.outputs]
  assert not [o for o in outputs if o.output_type == "error"]
  assert any("image/png" in o.get("data", {}) for o in outputs), "no plot was drawn"
