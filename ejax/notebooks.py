"""Execute the ablation notebooks headless: ``python -m ejax.notebooks [--inplace] [NOTEBOOK ...]``.

    python -m ejax.notebooks                                     # all notebooks/*.ipynb, smoke size
    EJAX_NOTEBOOK_SIZE=full python -m ejax.notebooks --inplace   # full size, outputs saved in the files

The kernel is ``python3`` of this interpreter's environment (ipykernel, from the ``dev`` extra) and
inherits this process's environment, so ``EJAX_NOTEBOOK_SIZE`` and the other ``EJAX_NOTEBOOK_*`` variables
(``ejax.sweep.notebook_settings``) reach it. A failing cell raises ``nbclient``'s ``CellExecutionError``
(exit status 1), naming the cell and its traceback.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

NOTEBOOK_DIR = pathlib.Path(__file__).resolve().parents[1] / "notebooks"


def execute(path: str | pathlib.Path, inplace: bool = False, timeout: int | None = None):
  """Run every cell of ``path`` in a fresh kernel (cwd: the notebook's folder). Returns (notebook with
  outputs, seconds); with ``inplace`` the outputs are written back to ``path``."""
  import nbclient
  import nbformat
  path = pathlib.Path(path)
  nb = nbformat.read(path, as_version=4)
  client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                   resources={"metadata": {"path": str(path.parent)}})
  t0 = time.perf_counter()
  client.execute()
  seconds = time.perf_counter() - t0
  if inplace:
    nbformat.write(nb, path)
  return nb, seconds


def main(argv=None) -> int:
  p = argparse.ArgumentParser(prog="python -m ejax.notebooks", description=__doc__.splitlines()[0])
  p.add_argument("notebooks", nargs="*", help="default: every notebooks/*.ipynb")
  p.add_argument("--inplace", action="store_true", help="save the outputs into the notebook files")
  p.add_argument("--timeout", type=int, default=None, help="seconds per cell (default: none)")
  args = p.parse_args(argv)
  paths = [pathlib.Path(n) for n in args.notebooks] or sorted(NOTEBOOK_DIR.glob("*.ipynb"))
  for path in paths:
    _, seconds = execute(path, args.inplace, args.timeout)
    print(f"{path}: ran in {seconds:.0f} s" + (", outputs saved" if args.inplace else ""), flush=True)
  return 0


if __name__ == "__main__":
  sys.exit(main())
