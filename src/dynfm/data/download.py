"""Verified local copies of upstream files: mirror first, then HTTP(S), never a half file.

``fetch(url, sha256, cache_dir=...)`` returns a path whose bytes hash to ``sha256``:

1. A mirror (``mirror=`` or ``$DYNFM_MIRROR``) laid out by URL, ``<mirror>/<host>/<path>``
   with the URL path percent-decoded (``%20`` is a space). A mirror is a plain folder or an
   ``http(s)://`` base URL. A mirror file with the wrong hash is an error (both hashes
   printed) and is never used.
2. The cache ``<cache_dir>/raw/<host>/<path>``, re-verified on every use.
3. A download to ``<dest>.part``; an interrupted transfer resumes with an HTTP ``Range``
   request (or restarts when the server ignores it), the result is verified and only then
   renamed into place (`dynfm.fileio.replace_synced`: fsync, ``os.replace``, atomic on one
   filesystem). A download with the wrong hash is deleted and reported with both hashes.

Offline with no usable mirror, and after a download that fails, the error says how to set one.
A local mirror that is not a folder is an error (a typo in ``$DYNFM_MIRROR`` would otherwise
send every fetch to the network). Only the standard library is used (``urllib``), so fetching
needs no extra dependency.
"""

from __future__ import annotations

import contextlib
import http.client
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

from dynfm.data.trajectory import DataError
from dynfm.fileio import replace_synced, sha256_file

CHUNK = 1 << 16
MIRROR_ENV = "DYNFM_MIRROR"
_HEX = set("0123456789abcdef")


class ChecksumError(DataError):
    """A file's sha256 differs from the one its dataset definition names."""


def url_to_relpath(url: str) -> Path:
    """``https://host/a%20b/c`` -> ``host/a b/c``: the mirror and cache layout (docs/design.md, "Where data lives")."""
    parts = urllib.parse.urlsplit(url)
    if not parts.netloc or not parts.path or parts.path.endswith("/"):
        raise DataError(f"download: {url!r} is not a URL of a file")
    segments = [urllib.parse.unquote(s) for s in parts.path.split("/") if s]
    if any(s in ("..", ".") or "/" in s or "\\" in s for s in segments):
        raise DataError(f"download: {url!r} has a path segment that would leave the mirror folder")
    return Path(parts.netloc, *segments)


def _check_hex(sha256: str, url: str) -> str:
    s = sha256.lower()
    if len(s) != 64 or set(s) - _HEX:
        raise DataError(f"download: {url}: {sha256!r} is not a sha256 hex digest")
    return s


def _mismatch(where: str, url: str, expected: str, actual: str) -> ChecksumError:
    return ChecksumError(
        f"checksum mismatch for {where} ({url}): expected sha256 {expected}, got {actual}; the file is not used"
    )


@contextlib.contextmanager
def _lock(path: Path) -> Iterator[None]:
    """A file lock around one download, so parallel builders do not write the same .part."""
    try:
        from filelock import FileLock
    except ImportError:  # pragma: no cover - filelock is a dependency, but stay usable without it
        yield
        return
    with FileLock(str(path) + ".lock"):
        yield


def fetch(
    url: str,
    sha256: str,
    *,
    cache_dir: Path | str,
    mirror: Path | str | None = None,
    offline: bool = False,
    retries: int = 3,
    timeout: float = 60.0,
    progress: Callable[[int], None] | None = None,
) -> Path:
    """A local copy of ``url`` whose sha256 is ``sha256`` (mirror, cache or download)."""
    expected = _check_hex(sha256, url)
    rel = url_to_relpath(url)
    mirror = mirror if mirror is not None else (os.environ.get(MIRROR_ENV) or None)
    mirror_url: str | None = None
    if mirror is not None:
        m = str(mirror)
        if m.startswith(("http://", "https://")):
            mirror_url = m.rstrip("/") + "/" + urllib.parse.quote(rel.as_posix())
        else:
            root = Path(m).expanduser()
            if not root.is_dir():
                raise DataError(
                    f"mirror {m}: no such folder (from {_mirror_origin(mirror)}); point {MIRROR_ENV} (or --mirror) at "
                    "a folder laid out as <mirror>/<host>/<path>, or unset it to download from upstream"
                )
            local = root / rel
            if local.is_file():
                actual = sha256_file(local)
                if actual != expected:
                    raise _mismatch(f"mirror file {local}", url, expected, actual)
                return local
            if offline:
                raise DataError(
                    f"offline and {url} is not in the mirror: expected it at {local} "
                    f"(mirror {m}; layout <mirror>/<host>/<path>)"
                )

    dest = Path(cache_dir).expanduser() / "raw" / rel
    if dest.is_file():
        actual = sha256_file(dest)
        if actual == expected:
            return dest
        # A cached file that no longer verifies is never used: set it aside and fetch again.
        dest.unlink()

    source = mirror_url or url
    if offline and mirror_url is None:
        raise DataError(
            f"offline and {url} is neither in a mirror nor in the cache ({dest}): set {MIRROR_ENV}=/path/to/mirror "
            "(or pass --mirror DIR), a folder laid out as <mirror>/<host>/<path>, e.g. ../shared/mirror"
        )
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    with _lock(part):
        if dest.is_file() and sha256_file(dest) == expected:  # another process finished it
            return dest
        try:
            _download(source, part, retries=retries, timeout=timeout, progress=progress)
        except DataError as exc:
            raise DataError(f"{exc}. {_mirror_hint(url, mirror)}") from exc
        actual = sha256_file(part)
        if actual != expected:
            part.unlink(missing_ok=True)
            raise _mismatch(f"download of {source}", url, expected, actual)
        replace_synced(part, dest)
    return dest


def _download(
    url: str, part: Path, *, retries: int, timeout: float, progress: Callable[[int], None] | None
) -> None:
    """Fill ``part`` with the bytes of ``url``, resuming with ``Range`` after a cut transfer."""
    last_error: Exception | None = None
    for attempt in range(retries + 1):
        have = part.stat().st_size if part.exists() else 0
        req = urllib.request.Request(url, headers={"User-Agent": "dynfm-fetch/1"})
        if have:
            req.add_header("Range", f"bytes={have}-")
        try:
            with urllib.request.urlopen(req, timeout=timeout) as resp:  # noqa: S310 - http(s) only, checked by caller
                status = resp.status
                if have and status == 206:
                    mode = "ab"
                    expected_total = _total_from_content_range(resp.headers.get("Content-Range"))
                else:  # 200: the server ignored the range (or there was none): start over
                    mode = "wb"
                    have = 0
                    length = resp.headers.get("Content-Length")
                    expected_total = int(length) if length and length.isdigit() else None
                with open(part, mode) as f:
                    while True:
                        block = resp.read(CHUNK)
                        if not block:
                            break
                        f.write(block)
                        if progress is not None:
                            progress(len(block))
            got = part.stat().st_size
            if expected_total is not None and got < expected_total:
                raise http.client.IncompleteRead(b"", expected_total - got)
            return
        except urllib.error.HTTPError as exc:
            if exc.code == 416 and have:  # the part is already complete (or bogus): verify decides
                return
            if exc.code in (404, 403, 410):
                raise DataError(f"download: {url}: HTTP {exc.code} {exc.reason}") from exc
            last_error = exc
        except (urllib.error.URLError, http.client.HTTPException, ConnectionError, TimeoutError, OSError) as exc:
            last_error = exc
        if attempt < retries:
            time.sleep(min(0.2 * 2**attempt, 2.0))
    raise DataError(
        f"download: {url}: failed after {retries + 1} attempts ({last_error}); the partial file {part} "
        "is kept and a rerun resumes it"
    )


def _mirror_origin(mirror: Path | str) -> str:
    """Where the mirror setting came from, for an error message."""
    return f"${MIRROR_ENV}" if os.environ.get(MIRROR_ENV) == str(mirror) else "--mirror"


def _mirror_hint(url: str, mirror: Path | str | None) -> str:
    """What to do when a download fails: where a mirror would have to hold the file."""
    rel = url_to_relpath(url).as_posix()
    if mirror is None:
        return (
            f"Without network, set {MIRROR_ENV}=/path/to/mirror (or pass --mirror DIR), a folder laid out by URL "
            f"that holds this file as <mirror>/{rel}"
        )
    return f"The mirror {mirror} ({MIRROR_ENV} or --mirror) does not hold it either: expected <mirror>/{rel}"


def _total_from_content_range(value: str | None) -> int | None:
    """``bytes 100-199/200`` -> 200 (None when the total is unknown)."""
    if not value or "/" not in value:
        return None
    total = value.rsplit("/", 1)[1].strip()
    return int(total) if total.isdigit() else None
