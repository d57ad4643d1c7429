"""Fetch a released demonstration set and unpack it where the trainer can read it.

    python -m ejax.data.download pusht [--dest DIR] [--url URL] [--sha256 HEX]

prints the path of the unpacked zarr store on stdout (messages go to stderr), so
``export EJAX_PUSHT_ZARR=$(python -m ejax.data.download pusht)`` works.

PushT comes from Diffusion Policy's own release (the README of github.com/real-stanford/diffusion_policy,
"Download Training Data": ``wget https://diffusion-policy.cs.columbia.edu/data/training/pusht.zip``
then ``unzip pusht.zip`` inside ``data/``). The archive holds one zarr v2 directory store::

    pusht.zip
    └── pusht/pusht_cchi_v7_replay.zarr/{.zgroup, .zattrs, data/{action,img,keypoint,n_contacts,state}/...,
                                         meta/episode_ends/...}

and it unpacks to ``<dest>/pusht/pusht_cchi_v7_replay.zarr``, the same relative layout as Diffusion
Policy's ``data/`` folder. No checksum is published for the archive, so the download is verified
structurally: the unpacked store must open with ``zarr_replay.read`` (every chunk present, episode ends
consistent) and hold the 206 episodes / 25,650 steps and the arrays and shapes of the release. A SHA-256
can still be demanded (``sha256=`` / ``--sha256``); the CLI prints the archive's SHA-256 after a
download so it can be pinned in ``DATASETS`` once known.

Steps, each safe to interrupt:
  1. ``<dest>/<name>.zip.part`` grows as bytes arrive; a later run resumes it with ``Range: bytes=<size>-``
     (206 Partial Content appends; a server that answers 200 is restarted from zero).
  2. A complete download is renamed ``<dest>/<name>.zip``, checked (size, SHA-256 when known, zip CRCs).
  3. The store is extracted into a temporary folder inside ``dest``, validated, then moved into place with
     ``os.replace``: the final path either holds a valid store or does not exist. A bad archive is deleted
     (so the next run downloads afresh) and a ``DownloadError`` names the file and what was expected.
  4. The archive is removed. A later call finds the valid store and returns without touching the network.

HTTP is the standard library's urllib (``file://`` URLs work too, for an archive already on disk).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import http.client
import os
import pathlib
import re
import shutil
import sys
import tempfile
import urllib.error
import urllib.request
import zipfile
import zlib

from ejax.data import errors

DATA_DIR_ENV = "EJAX_DATA_DIR"
_CHUNK = 1 << 20


class DownloadError(errors.DataError):
  """A download, archive or unpacked store that is not what the release should be."""


@dataclasses.dataclass(frozen=True)
class Spec:
  """One downloadable data set: where it comes from and what a correct copy looks like."""

  url: str
  store: str  # path of the zarr store inside the archive, and inside dest once unpacked
  num_episodes: int
  num_steps: int
  shapes: dict[str, tuple[int, ...]]  # data/<key> -> shape; the keys must be exactly these
  sha256: str | None = None  # of the archive; None: not published, verified structurally
  env_var: str = ""  # the variable the experiment reads the store's path from


DATASETS: dict[str, Spec] = {
    "pusht": Spec(
        url="https://diffusion-policy.cs.columbia.edu/data/training/pusht.zip",
        store="pusht/pusht_cchi_v7_replay.zarr",
        num_episodes=206,
        num_steps=25650,
        shapes={
            "action": (25650, 2),
            "img": (25650, 96, 96, 3),
            "keypoint": (25650, 9, 2),
            "n_contacts": (25650, 1),
            "state": (25650, 5),
        },
        env_var="EJAX_PUSHT_ZARR",
    ),
}


def _spec(name: str) -> Spec:
  if name not in DATASETS:
    raise ValueError(f"unknown data set {name!r}; known: {sorted(DATASETS)}")
  return DATASETS[name]


def default_dest() -> pathlib.Path:
  """``$EJAX_DATA_DIR`` if set, else ``~/.cache/ejax/data``."""
  env = os.environ.get(DATA_DIR_ENV)
  return pathlib.Path(env).expanduser() if env else pathlib.Path.home() / ".cache" / "ejax" / "data"


def store_path(name: str = "pusht", dest_dir: str | os.PathLike | None = None) -> pathlib.Path:
  """Where ``download(name, dest_dir)`` puts the unpacked store (whether or not it is there yet)."""
  dest = pathlib.Path(dest_dir).expanduser() if dest_dir is not None else default_dest()
  return dest / _spec(name).store


def check_store(path: str | os.PathLike, name: str = "pusht") -> None:
  """Raise DataError unless ``path`` is a complete, readable copy of the released store."""
  import zarr  # local: keep ``import ejax.data.download`` (and the CLI's --help) light

  from ejax.data import zarr_replay

  spec, path = _spec(name), str(path)
  keys = zarr_replay.list_keys(path)  # DataError for a missing path or a non-replay-buffer layout
  if keys != sorted(spec.shapes):
    raise errors.DataError(path, f"expected arrays data/{sorted(spec.shapes)}, found data/{keys}")
  small = [k for k in keys if k != "img"]  # read and validate everything but the 2.8 GB image array
  ds = zarr_replay.read(path, small)
  if ds.num_episodes != spec.num_episodes or ds.num_steps != spec.num_steps:
    raise errors.DataError(path, f"expected {spec.num_episodes} episodes / {spec.num_steps} steps, found "
                           f"{ds.num_episodes} / {ds.num_steps}", key="meta/episode_ends")
  data = zarr.open_group(path, mode="r")["data"]
  for key, shape in spec.shapes.items():
    arr = data[key]
    if tuple(arr.shape) != shape:
      raise errors.DataError(path, f"expected shape {shape}, found {tuple(arr.shape)}", key=f"data/{key}")
    if arr.nchunks_initialized != arr.nchunks:  # the read above checked the others; this covers img
      raise errors.DataError(path, f"expected {arr.nchunks} stored chunks, found {arr.nchunks_initialized}: "
                             "the store is incomplete", key=f"data/{key}")


def missing_data_message(path: str | os.PathLike, name: str = "pusht") -> str:
  """What to tell a user whose data set path does not exist: where we looked and how to get the data."""
  spec = _spec(name)
  target = store_path(name)
  return (f"{name} data not found at {path}.\n"
          f"  Download it ({spec.url}) with:\n"
          f"      python -m ejax.data.download {name}\n"
          f"  which unpacks it to {target} (${DATA_DIR_ENV} or --dest picks another folder), then\n"
          f"      export {spec.env_var}={target}\n"
          f"  or, if you already have a copy, set {spec.env_var} to its path.")


def _say(progress: bool, msg: str) -> None:
  if progress:
    print(msg, file=sys.stderr, flush=True)


_CONTENT_RANGE = re.compile(r"bytes\s+(\d+)-(\d+)/(\d+|\*)")


def _fetch(url: str, part: pathlib.Path, progress: bool, timeout: float) -> None:
  """Bring ``part`` up to the full archive, resuming from its current size. Raises DownloadError."""
  from tqdm import tqdm

  offset = part.stat().st_size if part.exists() else 0
  headers = {"User-Agent": "ejax-data-download", "Accept-Encoding": "identity"}
  if offset:
    headers["Range"] = f"bytes={offset}-"
  try:
    resp = urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=timeout)
  except urllib.error.HTTPError as e:
    if e.code == 416 and offset:  # Range Not Satisfiable: complete already, or the part is too long
      m = re.fullmatch(r"bytes\s+\*/(\d+)", e.headers.get("Content-Range", "") or "")
      if m and int(m.group(1)) == offset:
        return
      part.unlink()
      raise DownloadError(part, f"server refused to resume at byte {offset} (HTTP 416); the partial file "
                          "was deleted, run again to download from the start") from e
    raise DownloadError(url, f"could not download: HTTP {e.code} {e.reason}") from e
  except (urllib.error.URLError, OSError) as e:
    reason = getattr(e, "reason", e)
    raise DownloadError(url, f"could not download ({type(e).__name__}: {reason}); check the URL and the "
                        "network, or pass --url") from e
  with resp:
    status = getattr(resp, "status", None) or 200  # file:// responses carry no status
    if status == 206:
      m = _CONTENT_RANGE.fullmatch(resp.headers.get("Content-Range", "").strip())
      if not m or int(m.group(1)) != offset:
        raise DownloadError(url, f"expected a Content-Range starting at byte {offset}, got "
                            f"{resp.headers.get('Content-Range')!r}")
      total = int(m.group(3)) if m.group(3) != "*" else None
      mode = "ab"
    elif status == 200:
      if offset:
        _say(progress, f"server does not resume downloads (HTTP 200 to a Range request); restarting {url}")
      offset, mode = 0, "wb"
      length = resp.headers.get("Content-Length")
      total = int(length) if length and length.isdigit() else None
    else:
      raise DownloadError(url, f"expected HTTP 200 or 206, got {status}")
    bar = tqdm(total=total, initial=offset, unit="B", unit_scale=True, unit_divisor=1024,
               desc=part.name.removesuffix(".part"), disable=not progress, file=sys.stderr)
    size = offset
    try:
      with open(part, mode) as f, bar:
        while True:
          block = resp.read(_CHUNK)
          if not block:
            break
          f.write(block)
          size += len(block)
          bar.update(len(block))
    except (OSError, http.client.HTTPException) as e:  # the connection died; what arrived stays for a resume
      raise DownloadError(url, f"download interrupted at byte {size} of {total or '?'} "
                          f"({type(e).__name__}: {e}); run again to resume from {part}") from e
  if total is not None and size < total:
    raise DownloadError(url, f"download interrupted: got {size} of {total} bytes; run again to resume "
                        f"from {part}")
  if total is not None and size > total:
    part.unlink()
    raise DownloadError(url, f"expected {total} bytes, got {size}; the partial file was deleted, run again")


def _sha256(path: pathlib.Path) -> str:
  h = hashlib.sha256()
  with open(path, "rb") as f:
    for block in iter(lambda: f.read(_CHUNK), b""):
      h.update(block)
  return h.hexdigest()


def _store_prefix(zf: zipfile.ZipFile, archive: pathlib.Path, spec: Spec) -> str:
  """The member prefix of the store: ``pusht/pusht_cchi_v7_replay.zarr/``, or wherever the store sits."""
  want = spec.store.rstrip("/") + "/"
  names = zf.namelist()
  if want + ".zgroup" in names:
    return want
  base = want.rsplit("/", 2)[-2] + "/.zgroup"  # pusht_cchi_v7_replay.zarr/.zgroup at any depth
  found = sorted((n for n in names if n == base or n.endswith("/" + base)), key=len)
  if found:
    return found[0][:-len(".zgroup")]
  tops = sorted({n.split("/", 1)[0] for n in names})[:10]
  raise DownloadError(archive, f"expected the archive to hold the zarr store {want} (with {want}.zgroup), "
                      f"found top-level entries {tops}")


def _extract(archive: pathlib.Path, out: pathlib.Path, spec: Spec) -> None:
  """Extract the store's members into ``out`` (CRC-checked, no path escapes). Raises DownloadError."""
  try:
    with zipfile.ZipFile(archive) as zf:
      prefix = _store_prefix(zf, archive, spec)
      for info in zf.infolist():
        if not info.filename.startswith(prefix):
          continue
        rel = pathlib.PurePosixPath(info.filename[len(prefix):])
        if rel.is_absolute() or ".." in rel.parts:
          raise DownloadError(archive, f"expected member paths inside the store, found {info.filename!r}")
        target = out.joinpath(*rel.parts) if rel.parts else out
        if info.is_dir():
          target.mkdir(parents=True, exist_ok=True)
          continue
        target.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(info) as src, open(target, "wb") as dst:  # reading to the end checks the CRC
          shutil.copyfileobj(src, dst, _CHUNK)
  except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, zlib.error, NotImplementedError) as e:
    raise DownloadError(archive, f"expected a valid zip archive ({type(e).__name__}: {e})") from e


def _install(archive: pathlib.Path, final: pathlib.Path, name: str, spec: Spec, sha256: str | None,
             progress: bool) -> None:
  """Verify ``archive`` and move its store to ``final`` atomically; delete the archive if it is bad."""
  digest = _sha256(archive)
  _say(progress, f"sha256 of {archive.name}: {digest}")
  if sha256 is not None and digest != sha256.lower():
    archive.unlink()
    raise DownloadError(archive, f"expected SHA-256 {sha256.lower()}, got {digest}; the file was deleted, "
                        "run again to download it afresh")
  final.parent.mkdir(parents=True, exist_ok=True)
  tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{name}-unpack-", dir=final.parent))
  try:
    staged = tmp / final.name
    try:
      _extract(archive, staged, spec)
      check_store(staged, name)
    except errors.DataError as e:
      archive.unlink()
      where = "" if e.path == str(archive) else f" (in the unpacked copy {e.path})"
      raise DownloadError(archive, f"{e.expected}{where}; the archive was deleted, run again to download it "
                          "afresh", key=e.key) from e
    os.replace(staged, final)
  finally:
    shutil.rmtree(tmp, ignore_errors=True)
  archive.unlink()


def download(name: str = "pusht", dest_dir: str | os.PathLike | None = None, url: str | None = None,
             progress: bool = True, *, sha256: str | None = None, retries: int = 2,
             timeout: float = 60.0) -> pathlib.Path:
  """Download, verify and unpack data set ``name``; return the path of its zarr store.

  dest_dir: folder to put it in (default ``$EJAX_DATA_DIR`` or ``~/.cache/ejax/data``); the store lands at
    ``dest_dir / DATASETS[name].store``. A valid store already there is returned without any network.
  url: archive to fetch instead of the release's (a mirror, or ``file://`` for a local copy).
  sha256: the archive's expected SHA-256 (default: the pinned one, if any).
  retries: extra attempts, each resuming, when the connection drops inside this call.
  Raises DownloadError (a DataError) naming the file or URL and what was expected.
  """
  spec = _spec(name)
  dest = (pathlib.Path(dest_dir).expanduser() if dest_dir is not None else default_dest()).absolute()
  final = dest / spec.store
  if final.exists():
    try:
      check_store(final, name)
    except errors.DataError as e:
      raise DownloadError(final, f"a store exists here but is not a valid copy ({e}); delete it (or choose "
                          "another --dest) and run again") from e
    return final
  dest.mkdir(parents=True, exist_ok=True)
  part, archive = dest / f"{name}.zip.part", dest / f"{name}.zip"
  if not archive.exists():
    url = url or spec.url
    _say(progress, f"downloading {url} -> {part}" + (" (resuming)" if part.exists() else ""))
    for attempt in range(retries + 1):
      before = part.stat().st_size if part.exists() else 0
      try:
        _fetch(url, part, progress, timeout)
        break
      except DownloadError as e:  # retry only while bytes keep arriving (a dropped connection, not a bad URL)
        after = part.stat().st_size if part.exists() else 0
        if attempt == retries or after <= before:
          raise
        _say(progress, f"{e}\nretrying ({attempt + 1}/{retries}), resuming at byte {after}")
    os.replace(part, archive)
  _install(archive, final, name, spec, sha256 if sha256 is not None else spec.sha256, progress)
  return final


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(prog="python -m ejax.data.download",
                              description="Download, verify and unpack a released demonstration set; "
                              "prints the path of the unpacked store.")
  p.add_argument("name", choices=sorted(DATASETS))
  p.add_argument("--dest", default=None, help=f"folder to unpack into (default: ${DATA_DIR_ENV} or "
                 "~/.cache/ejax/data)")
  p.add_argument("--url", default=None, help="archive URL (default: the official release)")
  p.add_argument("--sha256", default=None, help="expected SHA-256 of the archive")
  p.add_argument("--no-progress", action="store_true", help="no progress bar or messages on stderr")
  args = p.parse_args(argv)
  try:
    path = download(args.name, args.dest, url=args.url, progress=not args.no_progress, sha256=args.sha256)
  except errors.DataError as e:
    print(f"error: {e}", file=sys.stderr)
    return 1
  with contextlib.suppress(BrokenPipeError):
    print(path)
  env_var = DATASETS[args.name].env_var
  _say(not args.no_progress, f"ready; point the trainer at it with: export {env_var}={path}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
