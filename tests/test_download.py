"""The downloader against a real HTTP server on 127.0.0.1 serving the upstream mirror.

No mocks: ``http.server`` runs in a thread, serving ``../shared/mirror`` (or ``$DYNFM_MIRROR``)
by URL layout. One handler honours ``Range`` and can cut a transfer half-way, to test resuming;
a plain ``SimpleHTTPRequestHandler`` (no ranges) tests the restart path.
"""

from __future__ import annotations

import hashlib
import http.server
import threading
import urllib.parse
from collections.abc import Iterator
from pathlib import Path

import pytest

from dynfm.data import download
from dynfm.data.download import ChecksumError, fetch
from dynfm.data.trajectory import DataError

IP02 = (
    "raw.githubusercontent.com/dfki-ric-underactuated-lab/robust_codesign/"
    "fb4dbdd855ae4b8ba6c3f0a596ff40b3d6d51935/results/cart_pole/realExperiments/167332rtc.csv"
)
HW = (
    "raw.githubusercontent.com/SensorsINI/CartPoleSimulation/29631817d1887ec46c4006a2ef144f35c2792d5d/"
    "SI_Toolkit_ApplicationSpecificFiles/Experiments/PhysicalData-1/Recordings V1/Test/Experiment-2500.csv"
)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class RangeHandler(http.server.SimpleHTTPRequestHandler):
    """Serves files with ``Range`` support; ``cut`` > 0 ends the next N transfers half-way."""

    cut = 0
    requests: list[dict] = []

    def log_message(self, *args) -> None:  # keep test output quiet
        pass

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        path = Path(self.translate_path(self.path))
        RangeHandler.requests.append({"path": self.path, "range": self.headers.get("Range")})
        if not path.is_file():
            self.send_error(404)
            return
        data = path.read_bytes()
        start = 0
        rng = self.headers.get("Range")
        if rng and rng.startswith("bytes="):
            start = int(rng[6:].split("-")[0])
            if start >= len(data):
                self.send_error(416)
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
        else:
            self.send_response(200)
        body = data[start:]
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Content-Type", "text/csv")
        self.end_headers()
        if RangeHandler.cut > 0:
            RangeHandler.cut -= 1
            self.wfile.write(body[: len(body) // 2])
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(body)


def _serve(handler: type, directory: Path) -> Iterator[str]:
    class H(handler):  # type: ignore[misc, valid-type]
        def __init__(self, *a, **kw):
            super().__init__(*a, directory=str(directory), **kw)

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), H)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture
def range_server(mirror_dir: Path) -> Iterator[str]:
    RangeHandler.cut = 0
    RangeHandler.requests = []
    yield from _serve(RangeHandler, mirror_dir)


@pytest.fixture
def plain_server(mirror_dir: Path) -> Iterator[str]:
    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

    yield from _serve(Quiet, mirror_dir)


def url(base: str, rel: str) -> str:
    return f"{base}/{urllib.parse.quote(rel)}"


def test_download_verifies_and_lands_atomically(range_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / HW
    u = url(range_server, HW)
    assert "%20" in u
    got = fetch(u, sha(src), cache_dir=tmp_path, mirror=None)
    host = urllib.parse.urlsplit(u).netloc
    assert got == tmp_path / "raw" / host / HW
    assert " " in str(got)  # %20 became a space, as in the mirror layout
    assert got.read_bytes() == src.read_bytes()
    assert not list(got.parent.glob("*.part"))
    # cached: a second call does not touch the network
    n = len(RangeHandler.requests)
    assert fetch(u, sha(src), cache_dir=tmp_path) == got
    assert len(RangeHandler.requests) == n


def test_cut_transfer_is_resumed_with_range(range_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / IP02
    RangeHandler.cut = 1
    got = fetch(url(range_server, IP02), sha(src), cache_dir=tmp_path)
    assert got.read_bytes() == src.read_bytes()
    ranges = [r["range"] for r in RangeHandler.requests]
    assert ranges[0] is None
    assert ranges[1] == f"bytes={src.stat().st_size // 2}-"  # resumed where the cut left it


def test_interrupted_part_is_resumed_by_a_later_call(range_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    """A transfer cut more often than the retries keeps its .part; the next fetch resumes it."""
    src = mirror_dir / IP02
    RangeHandler.cut = 10
    with pytest.raises(DataError, match="rerun resumes"):
        fetch(url(range_server, IP02), sha(src), cache_dir=tmp_path, retries=0)
    parts = list(tmp_path.rglob("*.part"))
    assert len(parts) == 1 and 0 < parts[0].stat().st_size < src.stat().st_size
    assert not parts[0].with_suffix("").exists()  # never renamed half
    RangeHandler.cut = 0
    got = fetch(url(range_server, IP02), sha(src), cache_dir=tmp_path)
    assert got.read_bytes() == src.read_bytes()
    assert RangeHandler.requests[-1]["range"] is not None


def test_server_without_ranges_restarts(plain_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / IP02
    u = url(plain_server, IP02)
    dest = download.url_to_relpath(u)
    part = tmp_path / "raw" / dest
    part = part.with_name(part.name + ".part")
    part.parent.mkdir(parents=True)
    part.write_bytes(b"garbage that is not a prefix of the file")
    got = fetch(u, sha(src), cache_dir=tmp_path)  # 200 to a Range request: start over
    assert got.read_bytes() == src.read_bytes()


def test_wrong_sha256_prints_both_and_keeps_nothing(range_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / IP02
    wrong = "0" * 64
    with pytest.raises(ChecksumError) as exc:
        fetch(url(range_server, IP02), wrong, cache_dir=tmp_path)
    assert wrong in str(exc.value) and sha(src) in str(exc.value)
    assert not [p for p in tmp_path.rglob("*") if p.is_file() and not p.name.endswith(".lock")]


def test_mirror_as_plain_folder(mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / HW
    upstream = "https://" + urllib.parse.quote(HW)
    got = fetch(upstream, sha(src), cache_dir=tmp_path, mirror=mirror_dir, offline=True)
    assert got == src  # read in place, nothing copied
    assert not (tmp_path / "raw").exists()


def test_mirror_over_http(range_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / IP02
    got = fetch("https://" + IP02, sha(src), cache_dir=tmp_path, mirror=range_server)
    assert got.read_bytes() == src.read_bytes()
    assert RangeHandler.requests[0]["path"].endswith("167332rtc.csv")


def test_mirror_file_with_wrong_hash_is_refused(mirror_dir: Path, tmp_path: Path) -> None:
    fake = tmp_path / "mirror"
    target = fake / IP02
    target.parent.mkdir(parents=True)
    target.write_bytes((mirror_dir / IP02).read_bytes() + b"tampered\n")
    with pytest.raises(ChecksumError) as exc:
        fetch("https://" + IP02, sha(mirror_dir / IP02), cache_dir=tmp_path / "c", mirror=fake, offline=True)
    assert sha(target) in str(exc.value) and sha(mirror_dir / IP02) in str(exc.value)
    assert "not used" in str(exc.value)


def test_cached_file_that_no_longer_verifies_is_replaced(range_server: str, mirror_dir: Path, tmp_path: Path) -> None:
    src = mirror_dir / IP02
    u = url(range_server, IP02)
    got = fetch(u, sha(src), cache_dir=tmp_path)
    got.write_bytes(b"corrupted")
    again = fetch(u, sha(src), cache_dir=tmp_path)
    assert again.read_bytes() == src.read_bytes()


def test_offline_without_mirror_says_how(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DYNFM_MIRROR", raising=False)
    with pytest.raises(DataError, match="DYNFM_MIRROR"):
        fetch("https://" + IP02, "a" * 64, cache_dir=tmp_path, offline=True)


def test_env_mirror_is_used(mirror_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DYNFM_MIRROR", str(mirror_dir))
    src = mirror_dir / IP02
    assert fetch("https://" + IP02, sha(src), cache_dir=tmp_path, offline=True) == src


def test_404_and_bad_inputs(range_server: str, tmp_path: Path) -> None:
    with pytest.raises(DataError, match="404"):
        fetch(url(range_server, "raw.githubusercontent.com/nope.csv"), "a" * 64, cache_dir=tmp_path, mirror=None)
    with pytest.raises(DataError, match="sha256"):
        fetch("https://" + IP02, "xyz", cache_dir=tmp_path)
    with pytest.raises(DataError, match="leave"):
        download.url_to_relpath("https://host/a/%2e%2e/b")


def test_missing_mirror_folder_is_an_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A typo in DYNFM_MIRROR is refused, not silently replaced by a download."""
    monkeypatch.setenv("DYNFM_MIRROR", str(tmp_path / "no-such-mirror"))
    with pytest.raises(DataError, match=r"no-such-mirror: no such folder \(from \$DYNFM_MIRROR\)"):
        fetch("https://" + IP02, "a" * 64, cache_dir=tmp_path / "c")
    assert not (tmp_path / "c").exists()  # nothing was fetched


def test_failed_download_names_the_mirror(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A download that cannot reach its host says how to work offline, and where the file would go."""
    monkeypatch.delenv("DYNFM_MIRROR", raising=False)
    with pytest.raises(DataError) as exc:  # port 9 on loopback: connection refused, no network needed
        fetch("http://127.0.0.1:9/a/b.csv", "a" * 64, cache_dir=tmp_path, retries=0)
    assert "failed after 1 attempts" in str(exc.value)
    assert "DYNFM_MIRROR" in str(exc.value) and "<mirror>/127.0.0.1:9/a/b.csv" in str(exc.value)
