"""Execute the ablation notebooks headless: ``python -m ejax.notebooks [--inplace] [NOTEBOOK ...]``.

    python -m ejax.notebooks                                     # all notebooks/*.ipynb, smoke size
    EJAX_NOTEBOOK_SIZE=full python -m ejax.notebooks --inplace   # full size, outputs saved in the files

``--runner jupyter`` (the default where nbclient and ipykernel import; the tests use it): a fresh ``python3``
kernel of this interpreter's environment, which inherits this process's environment, so
``EJAX_NOTEBOOK_SIZE`` and the other ``EJAX_NOTEBOOK_*`` variables (``ejax.sweep.notebook_settings``) reach
it; a failing cell raises nbclient's ``CellExecutionError``. ``--runner inline`` (the default elsewhere,
e.g. the offline GPU image, which has no Jupyter): the cells run in this process, one namespace, their
printed text and matplotlib figures (PNG) saved as the cells' outputs; a failing cell raises its error.
Either way the exit status is 1 on a failure and the working directory is this process's.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import json
import os
import pathlib
import sys
import time

NOTEBOOK_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"
RUNNERS = ("jupyter", "inline")


def default_runner() -> str:
  try:
    import ipykernel  # noqa: F401
    import nbclient  # noqa: F401
  except ImportError:
    return "inline"
  return "jupyter"


def execute(path: str | pathlib.Path, inplace: bool = False, timeout: int | None = None,
            runner: str | None = None):
  """Run every cell of ``path`` top to bottom. Returns (notebook as a dict-like with outputs, seconds);
  with ``inplace`` the outputs are written back to ``path``."""
  runner = runner or default_runner()
  if runner not in RUNNERS:
    raise ValueError(f"unknown runner {runner!r}; valid: {', '.join(RUNNERS)}")
  path = pathlib.Path(path)
  t0 = time.perf_counter()
  nb = _jupyter(path, timeout) if runner == "jupyter" else _inline(path)
  seconds = time.perf_counter() - t0
  if inplace:
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")
  return nb, seconds


def _jupyter(path: pathlib.Path, timeout: int | None):
  import nbclient
  import nbformat
  nb = nbformat.read(path, as_version=4)
  nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                          resources={"metadata": {"path": os.getcwd()}}).execute()
  return nb


def _inline(path: pathlib.Path) -> dict:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  nb = json.loads(path.read_text())
  namespace = {"__name__": "__main__"}
  count = 0
  for cell in nb["cells"]:
    if cell["cell_type"] != "code":
      continue
    count += 1
    source = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
      exec(compile(source, f"{path.name} cell {count}", "exec"), namespace)
    printed = text.getvalue()
    outputs = [{"output_type": "stream", "name": "stdout", "text": printed}] if printed else []
    for num in plt.get_fignums():
      png = io.BytesIO()
      plt.figure(num).savefig(png, format="png", bbox_inches="tight")
      outputs.append({"output_type": "display_data", "metadata": {},
                      "data": {"image/png": base64.b64encode(png.getvalue()).decode("ascii"),
                               "text/plain": f"<Figure {num}>"}})
    plt.close("all")
    cell["outputs"], cell["execution_count"] = outputs, count
  return nb


def parse_args(argv=None) -> argparse.Namespace:
  p = argparse.ArgumentParser(prog="python -m ejax.notebooks", description=__doc__.splitlines()[0])
  p.add_argument("notebooks", nargs="*", help="default: every notebooks/*.ipynb")
  p.add_argument("--inplace", action="store_true", help="save the outputs into the notebook files")
  p.add_argument("--timeout", type=int, default=None, help="jupyter runner: seconds per cell (default: none)")
  p.add_argument("--runner", choices=RUNNERS, default=None,
                 help="jupyter (a kernel; default where nbclient and ipykernel import) or inline")
  return p.parse_args(argv)


def main(argv=None) -> int:
  args = parse_args(argv)
  paths = [pathlib.Path(n) for n in args.notebooks] or sorted(NOTEBOOK_DIR.glob("*.ipynb"))
  runner = args.runner or default_runner()
  for path in paths:
    _, seconds = execute(path, args.inplace, args.timeout, runner)
    saved = ", outputs saved" if args.inplace else ""
    print(f"{path}: ran in {seconds:.0f} s ({runner}){saved}", flush=True)
  return 0


if __name__ == "__main__":
  sys.exit(main())
