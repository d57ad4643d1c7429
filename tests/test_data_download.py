"""ejax.data.download against a local HTTP server that serves a zip built from the shared PushT store."""

from __future__ import annotations

import filecmp
import http.server
import os
import pathlib
import re
import socket
import subprocess
import sys
import threading
import zipfile

import numpy as np
import pytest

from ejax.data import download, errors, zarr_replay

STORE = download.DATASETS["pusht"].store  # pusht/pusht_cchi_v7_replay.zarr


def _zip_store(store: pathlib.Path, out: pathlib.Path, skip: str | None = None) -> pathlib.Path:
  """Zip ``store`` as the release does: every entry under pusht/pusht_cchi_v7_replay.zarr/ (stored, fast)."""
  with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zf:
    for root, dirs, files in os.walk(store):
      dirs.sort()
      rel_root = pathlib.Path(root).relative_to(store)
      zf.writestr(f"{pathlib.PurePosixPath(STORE, rel_root.as_posix())}/", b"")  # directory entry
      for name in sorted(files):
        rel = (rel_root / name).as_posix()
        if rel != skip:
          zf.write(os.path.join(root, name), f"{STORE}/{rel}")
  return out


@pytest.fixture(scope="module")
def pusht_zip(pusht_zarr, tmp_path_factory) -> bytes:
  return _zip_store(pusht_zarr, tmp_path_factory.mktemp("zip") / "pusht.zip").read_bytes()


class _Server:
  """A one-file HTTP server with Range support. ``requests`` records each GET's Range header (or None).

  ranges=False answers 200 with the whole file to every request; drop_first=k sends only half the body of
  the first k responses (after a Content-Length for all of it) and closes the connection.
  """

  def __init__(self, data: bytes, *, ranges: bool = True, drop_first: int = 0):
    self.data, self.ranges, self.drop_first = data, ranges, drop_first
    self.requests: list[str | None] = []
    outer = self

    class Handler(http.server.BaseHTTPRequestHandler):
      def do_GET(self):  # noqa: N802 (http.server's naming)
        rng = self.headers.get("Range")
        outer.requests.append(rng)
        n, start = len(outer.data), 0
        m = re.fullmatch(r"bytes=(\d+)-", rng or "")
        if m and outer.ranges:
          start = int(m.group(1))
          if start >= n:
            self.send_response(416)
            self.send_header("Content-Range", f"bytes */{n}")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
          self.send_response(206)
          self.send_header("Content-Range", f"bytes {start}-{n - 1}/{n}")
        else:
          self.send_response(200)
        body = outer.data[start:]
        self.send_header("Content-Type", "application/zip")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if len(outer.requests) <= outer.drop_first:
          body = body[:len(body) // 2]  # then return: HTTP/1.0, the server closes the connection
        self.wfile.write(body)

      def log_message(self, *args):
        pass

    self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/pusht.zip"
    self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)
    self.thread.start()

  def close(self):
    self.httpd.shutdown()
    self.httpd.server_close()


@pytest.fixture
def serve():
  servers = []

  def start(data: bytes, **kw) -> _Server:
    servers.append(_Server(data, **kw))
    return servers[-1]

  yield start
  for s in servers:
    s.close()


def _same_tree(a: pathlib.Path, b: pathlib.Path) -> bool:
  files = lambda root: sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
  fa, fb = files(a), files(b)
  if fa != fb:
    return False
  _, mismatch, err = filecmp.cmpfiles(a, b, fa, shallow=False)
  return not mismatch and not err


def _leftovers(dest: pathlib.Path) -> list[str]:
  """Everything in dest but the folder the store lives in when that folder is empty."""
  return sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*") if not p.is_dir() or any(p.iterdir()))


def _closed_port_url() -> str:
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
  return f"http://127.0.0.1:{port}/pusht.zip"


def test_download_unpacks_a_readable_store(pusht_zarr, pusht_zip, serve, tmp_path):
  server = serve(pusht_zip)
  path = download.download("pusht", tmp_path, url=server.url, progress=False)
  assert path == tmp_path / "pusht" / "pusht_cchi_v7_replay.zarr" == download.store_path("pusht", tmp_path)
  assert server.requests == [None]
  ds = zarr_replay.read(path, ["state", "action"])
  assert (ds.num_episodes, ds.num_steps) == (206, 25650)
  np.testing.assert_array_equal(ds.data["action"], zarr_replay.read(pusht_zarr, ["action"]).data["action"])
  assert _same_tree(path, pusht_zarr)
  assert sorted(p.name for p in tmp_path.iterdir()) == ["pusht"]  # no .part, .zip or unpack folder left


def test_resume_sends_range_and_gives_the_same_store(pusht_zarr, pusht_zip, serve, tmp_path):
  server = serve(pusht_zip)
  n = len(pusht_zip) // 3
  (tmp_path / "pusht.zip.part").write_bytes(pusht_zip[:n])
  path = download.download("pusht", tmp_path, url=server.url, progress=False)
  assert server.requests == [f"bytes={n}-"]
  assert _same_tree(path, pusht_zarr)


def test_server_without_ranges_restarts_from_zero(pusht_zarr, pusht_zip, serve, tmp_path):
  server = serve(pusht_zip, ranges=False)
  (tmp_path / "pusht.zip.part").write_bytes(b"x" * 1000)  # appending to this would corrupt the archive
  path = download.download("pusht", tmp_path, url=server.url, progress=False)
  assert server.requests == ["bytes=1000-"]
  assert _same_tree(path, pusht_zarr)


def test_complete_part_file_is_used_after_416(pusht_zarr, pusht_zip, serve, tmp_path):
  server = serve(pusht_zip)
  (tmp_path / "pusht.zip.part").write_bytes(pusht_zip)  # killed between the last byte and the rename
  path = download.download("pusht", tmp_path, url=server.url, progress=False)
  assert server.requests == [f"bytes={len(pusht_zip)}-"]
  assert _same_tree(path, pusht_zarr)


def test_dropped_connection_then_second_call_resumes(pusht_zarr, pusht_zip, serve, tmp_path):
  server = serve(pusht_zip, drop_first=1)
  with pytest.raises(download.DownloadError, match="interrupted") as e:
    download.download("pusht", tmp_path, url=server.url, progress=False, retries=0)
  assert isinstance(e.value, errors.DataError) and server.url in str(e.value)
  part = tmp_path / "pusht.zip.part"
  half = len(pusht_zip) // 2
  assert part.stat().st_size == half
  assert not (tmp_path / STORE).exists()
  path = download.download("pusht", tmp_path, url=server.url, progress=False, retries=0)
  assert server.requests == [None, f"bytes={half}-"]
  assert _same_tree(path, pusht_zarr)
  assert not part.exists()


def test_dropped_connection_is_retried_within_one_call(pusht_zarr, pusht_zip, serve, tmp_path):
  server = serve(pusht_zip, drop_first=1)
  path = download.download("pusht", tmp_path, url=server.url, progress=False)
  assert server.requests == [None, f"bytes={len(pusht_zip) // 2}-"]
  assert _same_tree(path, pusht_zarr)


@pytest.mark.parametrize("damage", ["garbage", "flipped_byte"])
def test_corrupt_zip_leaves_nothing_and_deletes_the_download(pusht_zip, serve, tmp_path, damage):
  if damage == "garbage":
    data = b"not a zip" * 1000
  else:  # a stored chunk file's byte changes: the zip opens, the CRC check fails on extraction
    data = bytearray(pusht_zip)
    data[len(data) // 2] ^= 0xFF
    data = bytes(data)
  server = serve(data)
  with pytest.raises(download.DownloadError, match="expected a valid zip archive") as e:
    download.download("pusht", tmp_path, url=server.url, progress=False)
  assert str(tmp_path / "pusht.zip") in str(e.value)
  assert _leftovers(tmp_path) == []  # no store, no half-unpacked folder, no .part / .zip
  # The next run downloads afresh (no Range request), here the good archive.
  server.data = pusht_zip
  download.download("pusht", tmp_path, url=server.url, progress=False)
  assert server.requests == [None, None]


def test_archive_missing_a_chunk_fails_the_structural_check(pusht_zarr, serve, tmp_path):
  chunk = sorted(p.name for p in (pusht_zarr / "data" / "state").iterdir() if not p.name.startswith("."))[0]
  data = _zip_store(pusht_zarr, tmp_path / "bad.zip", skip=f"data/state/{chunk}").read_bytes()
  dest = tmp_path / "dest"
  with pytest.raises(download.DownloadError, match="stored chunks") as e:
    download.download("pusht", dest, url=serve(data).url, progress=False)
  assert e.value.key == "data/state"
  assert _leftovers(dest) == []


def test_wrong_store_in_the_archive_is_rejected(write_replay_zarr, serve, tmp_path):
  shapes = {k: (6,) + s[1:] for k, s in download.DATASETS["pusht"].shapes.items()}  # right keys, 6 steps
  small = write_replay_zarr({k: np.zeros(s, np.float32) for k, s in shapes.items()}, [2, 6])
  data = _zip_store(small, tmp_path / "small.zip").read_bytes()
  dest = tmp_path / "dest"
  with pytest.raises(download.DownloadError, match="expected 206 episodes / 25650 steps, found 2 / 6"):
    download.download("pusht", dest, url=serve(data).url, progress=False)
  assert _leftovers(dest) == []


def test_archive_without_the_store_names_what_it_found(serve, tmp_path):
  with zipfile.ZipFile(tmp_path / "other.zip", "w") as zf:
    zf.writestr("something/else.txt", "hi")
  with pytest.raises(download.DownloadError, match=r"pusht/pusht_cchi_v7_replay.zarr/.*\['something'\]"):
    download.download("pusht", tmp_path / "dest", url=serve((tmp_path / "other.zip").read_bytes()).url,
                      progress=False)


def test_member_escaping_the_store_is_rejected(serve, tmp_path):
  with zipfile.ZipFile(tmp_path / "evil.zip", "w") as zf:
    zf.writestr(f"{STORE}/.zgroup", '{"zarr_format": 2}')
    zf.writestr(f"{STORE}/../../escaped.txt", "x")
  dest = tmp_path / "dest"
  with pytest.raises(download.DownloadError, match="expected member paths inside the store"):
    download.download("pusht", dest, url=serve((tmp_path / "evil.zip").read_bytes()).url, progress=False)
  assert _leftovers(dest) == [] and not (tmp_path / "escaped.txt").exists()


def test_relative_dest_gives_an_absolute_path(pusht_zip, serve, tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)
  path = download.download("pusht", "rel", url=serve(pusht_zip).url, progress=False)
  assert path.is_absolute() and path == tmp_path / "rel" / STORE


def test_sha256_mismatch_deletes_the_download(pusht_zip, serve, tmp_path):
  with pytest.raises(download.DownloadError, match="expected SHA-256 0000"):
    download.download("pusht", tmp_path, url=serve(pusht_zip).url, progress=False, sha256="0" * 64)
  assert _leftovers(tmp_path) == []


def test_present_store_needs_no_network(pusht_zip, serve, tmp_path):
  server = serve(pusht_zip)
  first = download.download("pusht", tmp_path, url=server.url, progress=False)
  again = download.download("pusht", tmp_path, url=_closed_port_url(), progress=False)
  assert again == first and server.requests == [None]


def test_invalid_present_store_is_reported_not_replaced(tmp_path):
  (tmp_path / STORE).mkdir(parents=True)
  with pytest.raises(download.DownloadError, match="not a valid copy.*delete it"):
    download.download("pusht", tmp_path, url=_closed_port_url(), progress=False)
  assert (tmp_path / STORE).is_dir()


def test_file_url_and_env_default_dest(pusht_zarr, tmp_path, monkeypatch):
  archive = _zip_store(pusht_zarr, tmp_path / "pusht.zip")
  monkeypatch.setenv("EJAX_DATA_DIR", str(tmp_path / "data"))
  path = download.download("pusht", url=archive.as_uri(), progress=False)
  assert path == tmp_path / "data" / STORE
  assert archive.exists()  # the source of a file:// URL is not touched
  assert zarr_replay.read(path, ["state"]).num_episodes == 206


def test_missing_data_message(tmp_path, monkeypatch):
  monkeypatch.setenv("EJAX_DATA_DIR", str(tmp_path))
  msg = download.missing_data_message("/nowhere/pusht_cchi_v7_replay.zarr")
  assert "/nowhere/pusht_cchi_v7_replay.zarr" in msg
  assert "python -m ejax.data.download pusht" in msg
  assert "EJAX_PUSHT_ZARR" in msg and "EJAX_DATA_DIR" in msg
  assert str(tmp_path / STORE) in msg


def _cli(*args: str, tmp_path: pathlib.Path) -> subprocess.CompletedProcess:
  env = {**os.environ, "EJAX_DATA_DIR": str(tmp_path / "unused")}
  return subprocess.run([sys.executable, "-m", "ejax.data.download", *args], capture_output=True, text=True,
                        env=env, timeout=60)


def test_cli_prints_the_path(pusht_zip, serve, tmp_path):
  server = serve(pusht_zip)
  r = _cli("pusht", "--dest", str(tmp_path / "d"), "--url", server.url, tmp_path=tmp_path)
  assert r.returncode == 0, r.stderr
  assert r.stdout.strip() == str(tmp_path / "d" / STORE)
  assert "sha256 of pusht.zip" in r.stderr and "export EJAX_PUSHT_ZARR=" in r.stderr
  assert not (tmp_path / "unused").exists()


def test_cli_unreachable_url_fails_clearly(tmp_path):
  url = _closed_port_url()
  r = _cli("pusht", "--dest", str(tmp_path / "d"), "--url", url, "--no-progress", tmp_path=tmp_path)
  assert r.returncode == 1
  assert r.stdout == ""
  assert r.stderr.startswith(f"error: {url}: could not download") and "Traceback" not in r.stderr
  assert not (tmp_path / "d" / STORE).exists()
