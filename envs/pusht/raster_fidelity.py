"""How closely envs.pusht.raster reproduces the recorded demonstration frames (data/img).

    python -m envs.pusht.raster_fidelity [--zarr PATH] [--out envs/pusht/FIDELITY.md] [--png PATH] [--limit N]

Renders every recorded state (25,650 at 96 px) under jit(vmap) in chunks, compares with the recorded frame
(0..255), and writes the "## Rendering" section of FIDELITY.md (replacing an earlier one, leaving the rest)
plus a side-by-side PNG (recorded | ours | |diff| x 4) of the worst, a median and two spread-out frames.
"""

from __future__ import annotations

import datetime
import pathlib
import platform
import re
import time

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import zarr

from envs.pusht import fidelity, raster

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_PNG = HERE / "raster_side_by_side.png"
CHUNK = 512


def compare(zarr_path, limit: int | None = None, chunk: int = CHUNK) -> dict[str, np.ndarray]:
  """Per-frame error statistics of the rasteriser against data/img, chunk by chunk (the frames are 2.8 GB)."""
  root = zarr.open(str(zarr_path), mode="r")
  state_Nx5 = np.asarray(root["data/state"][:], np.float32)
  n = len(state_Nx5) if limit is None else min(limit, len(state_Nx5))
  # One compiled shape: the last chunk is padded with its own last state and the padding dropped.
  render = jax.jit(jax.vmap(raster.render))
  abs_sum, sq_sum, big = np.zeros(n), np.zeros(n), np.zeros(n)
  for lo in range(0, n, chunk):
    hi = min(lo + chunk, n)
    batch_Cx5 = np.concatenate([state_Nx5[lo:hi], np.repeat(state_Nx5[hi - 1:hi], chunk - (hi - lo), 0)])
    ours = np.asarray(render(jnp.asarray(batch_Cx5)))[: hi - lo].astype(np.float32)
    diff = ours - np.asarray(root["data/img"][lo:hi], np.float32)
    abs_sum[lo:hi] = np.abs(diff).mean((1, 2, 3))
    sq_sum[lo:hi] = np.square(diff).mean((1, 2, 3))
    big[lo:hi] = (np.abs(diff).max(-1) > 32).mean((1, 2))
  return {"mae": abs_sum, "mse": sq_sum, "big": big, "n": n}


def psnr(mse) -> float:
  return float(10 * np.log10(255.0**2 / max(float(mse), 1e-12)))


def side_by_side(zarr_path, frames: list[int], png_path, zoom: int = 2) -> None:
  """Rows of recorded | ours | |diff| x 4 (clipped), nearest-neighbour zoomed, as an RGB PNG."""
  root = zarr.open(str(zarr_path), mode="r")
  state_Fx5 = np.asarray(root["data/state"][:][frames], np.float32)
  ours = np.asarray(jax.jit(jax.vmap(raster.render))(jnp.asarray(state_Fx5)))
  rows = []
  for k, i in enumerate(frames):
    rec = np.asarray(root["data/img"][i], np.float32)
    diff = np.clip(np.abs(ours[k].astype(np.float32) - rec) * 4, 0, 255)
    rows.append(np.concatenate([rec, ours[k].astype(np.float32), diff], 1).astype(np.uint8))
  img = np.concatenate(rows, 0)
  img = cv2.resize(img, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST)
  cv2.imwrite(str(png_path), img[..., ::-1])


def section(stats, zarr_path, png_path, frames, seconds: float) -> str:
  mae, n = stats["mae"], stats["n"]
  worst = np.argsort(mae)[::-1][:3]
  lines = [
    "## Rendering: envs.pusht.raster against the recorded frames (data/img)",
    f"Command: `python -m envs.pusht.raster_fidelity --zarr {zarr_path}`  ",
    f"Date: {datetime.date.today().isoformat()}; host CPU ({platform.machine()}), jax {jax.__version__},"
    f" jit(vmap) over chunks of {CHUNK}; {n} frames at 96 x 96 in {seconds:.0f} s"
    f" ({1e3 * seconds / n:.1f} ms a frame on CPU).",
    "Target: mean absolute error <= 6 per pixel-channel (0..255).",
    "",
    f"- **MAE {mae.mean():.3f}** per pixel-channel over all {n} frames; per frame median"
    f" {np.median(mae):.3f}, p99 {np.percentile(mae, 99):.3f}, max {mae.max():.3f}",
    f"- **PSNR {psnr(stats['mse'].mean()):.1f} dB** (all pixels pooled); worst frame"
    f" {psnr(stats['mse'].max()):.1f} dB",
    f"- pixels off by more than 32 in some channel: {100 * stats['big'].mean():.3f} % (worst frame"
    f" {100 * stats['big'].max():.2f} %)",
    "- worst frames: " + ", ".join(f"{i} (MAE {mae[i]:.3f})" for i in worst),
    f"- picture: `{pathlib.Path(png_path).name}`, rows = frames {', '.join(map(str, frames))}"
    " (worst, median, two spread out); columns recorded | ours | |diff| x 4",
    "",
    "How: the frames are a 512-px drawing shrunk by cv2 INTER_LINEAR, which reads only the two 512-px",
    "pixels around each output position per axis; the rasteriser evaluates the scene at exactly those taps",
    "(exact box / disc distances, a 1-px coverage ramp grown by 0.5 px, fitted: grow 0 gives MAE 0.84, 1.0",
    "gives 1.59 on a 300-frame sample) and blends them with cv2's weights. What remains is edge pixels:",
    "the original drawing's anti-aliasing rule (integer-rounded vertices, its own edge ramp) is not a",
    "distance ramp, so edge pixels differ by a few levels, and uint8 rounding differs by one at blends.",
    "For scale: the OpenCV drawing it replaces (render.py before, cv2 LINE_AA at 512 px then resize) scored",
    "MAE 0.21 on 40 frames. Cost: ~4.5 MFLOP a frame at 96 px (36,864 taps); no GPU timing here.",
    "(envs.pusht.fidelity keeps this section, the last of the file, when it rewrites FIDELITY.md.)",
  ]
  return "\n".join(lines) + "\n"


def write_section(md_path, text: str) -> None:
  """Replace the '## Rendering' section of md_path (up to the next '## ' heading), or append it."""
  path = pathlib.Path(md_path)
  old = path.read_text() if path.exists() else ""
  pattern = re.compile(r"^## Rendering.*?(?=^## |\Z)", re.S | re.M)
  if pattern.search(old):
    new = pattern.sub(lambda _: text + "\n", old, count=1)
  else:
    new = old.rstrip() + "\n\n" + text
  path.write_text(new)


def main(argv=None) -> None:
  import argparse

  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--zarr", default=str(fidelity.DEFAULT_ZARR))
  parser.add_argument("--out", default=str(HERE / "FIDELITY.md"))
  parser.add_argument("--png", default=str(DEFAULT_PNG))
  parser.add_argument("--limit", type=int, default=None, help="only the first N frames (quick look)")
  args = parser.parse_args(argv)
  t0 = time.time()
  stats = compare(args.zarr, args.limit)
  seconds = time.time() - t0
  order = np.argsort(stats["mae"])
  frames = [int(order[-1]), int(order[len(order) // 2]), int(stats["n"] // 3), int(2 * stats["n"] // 3)]
  side_by_side(args.zarr, frames, args.png)
  text = section(stats, args.zarr, args.png, frames, seconds)
  print(text)
  write_section(args.out, text)


if __name__ == "__main__":
  main()
