"""Every notebook in notebooks/ runs top to bottom headless, at the smoke size, in a fresh python3 kernel;
a failing cell fails the test (the runner exits 1 with nbclient's CellExecutionError: the cell and its
traceback)."""

import json
import os
import pathlib
import subprocess
import sys
import time

import pytest
from conftest import FAST_COMPILE

from ejax import notebooks

REPO = pathlib.Path(__file__).resolve().parents[1]
EXPECTED = {"ablation_alpha", "ablation_width", "ablation_adaln_noise", "multimodality"}
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
# Smoke numbers mean nothing, so the kernel's XLA skips its slow optimisations (conftest's FAST_COMPILE,
# whatever the run's XLA_FLAGS): compiling is most of the smoke run's time (the PushT env alone is ~25 s per
# evaluation graph on this CPU with XLA's defaults).
PARALLEL = 2  # compiling is single-threaded: two notebooks at once use both cores of the CI machine


def test_the_issue_s_notebooks_are_there():
  assert {p.stem for p in NOTEBOOKS} >= EXPECTED


@pytest.fixture(scope="module")
def executed(pusht_zarr, tmp_path_factory):
  """Each notebook executed (copies, outputs saved) by ``python -m ejax.notebooks --runner jupyter``, two
  at a time: {stem: (exit status, log tail, executed notebook or None, seconds)}."""
  out = tmp_path_factory.mktemp("notebooks")
  env = dict(os.environ, EJAX_NOTEBOOK_SIZE="smoke", EJAX_PUSHT_ZARR=str(pusht_zarr), XLA_FLAGS=FAST_COMPILE)
  pending, running, done = list(NOTEBOOKS), {}, {}
  while pending or running:
    while pending and len(running) < PARALLEL:
      src = pending.pop(0)
      copy = out / src.name
      copy.write_text(src.read_text())
      log = open(out / f"{src.stem}.log", "w")
      cmd = [sys.executable, "-m", "ejax.notebooks", "--runner", "jupyter", "--inplace", str(copy)]
      running[src.stem] = (subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT),
                           copy, log, time.monotonic())
    for stem, (proc, copy, log, t0) in list(running.items()):
      if proc.poll() is not None:
        log.close()
        tail = (out / f"{stem}.log").read_text()[-4000:]
        nb = json.loads(copy.read_text()) if proc.returncode == 0 else None
        done[stem] = (proc.returncode, tail, nb, time.monotonic() - t0)
        del running[stem]
    time.sleep(0.5)
  return done


@pytest.mark.slow
@pytest.mark.timeout(1200)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_headless_at_smoke_size(path, executed):
  status, tail, nb, _ = executed[path.stem]
  assert status == 0, tail
  code = [c for c in nb["cells"] if c["cell_type"] == "code"]
  assert code and all(c["execution_count"] for c in code)
  outputs = [o for c in code for o in c["outputs"]]
  assert not [o for o in outputs if o["output_type"] == "error"]
  assert any("image/png" in o.get("data", {}) for o in outputs), "no plot was drawn"


def _tiny_notebook(path, *sources):
  cells = [{"cell_type": "markdown", "metadata": {}, "source": "# tiny"}]
  cells += [{"cell_type": "code", "metadata": {}, "source": src, "outputs": [], "execution_count": None}
            for src in sources]
  path.write_text(json.dumps({"cells": cells, "metadata": {}, "nbformat": 4, "nbformat_minor": 5}))
  return path


def test_inline_runner_saves_text_and_figures_and_stops_at_a_failing_cell(tmp_path):
  """The runner for machines without Jupyter (the GPU image): one namespace, outputs kept in the file."""
  path = _tiny_notebook(tmp_path / "ok.ipynb", "x = 21\nprint('half', x)",
                        "import matplotlib.pyplot as plt\nplt.plot([0, 1], [x, 2 * x])")
  notebooks.execute(path, inplace=True, runner="inline")
  saved = json.loads(path.read_text())
  first, second = [c for c in saved["cells"] if c["cell_type"] == "code"]
  assert first["outputs"][0]["text"] == "half 21\n" and first["execution_count"] == 1
  assert second["outputs"][0]["data"]["image/png"].startswith("iVBOR")  # base64 of a PNG header
  bad = _tiny_notebook(tmp_path / "bad.ipynb", "print('before')", "raise RuntimeError('cell failed')",
                       "print('never')")
  before = bad.read_text()
  with pytest.raises(RuntimeError, match="cell failed"):
    notebooks.execute(bad, inplace=True, runner="inline")
  assert bad.read_text() == before  # a failed run leaves the file as it was
