"""The built index.html in a real headless Chromium: the tables sort and the plots render.

A probe script is appended to a copy of the page; on ``load`` it clicks a header (through a real
``click`` event), reads the column back, clicks again, checks every image decoded, and writes the
findings into the DOM, which ``--dump-dom`` returns. Chromium runs without network, sandbox,
GPU or a profile of the user (a fresh ``--user-data-dir``). Skipped where Chromium is missing
(``make test`` installs Debian's ``chromium`` first).
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from dynfm.leaderboard.cli import build_leaderboard
from test_harness_toys import make_results, toy_sha

CHROMIUM = next(
    (
        p
        for p in ("/usr/bin/chromium", shutil.which("chromium") or "", shutil.which("chromium-browser") or "")
        if p and Path(p).exists()
    ),
    None,
)

PROBE = r"""
<script>
window.addEventListener('load', function () {
  var out = {};
  try {
    var table = document.getElementById('ds-toy-toy-a@v1');
    var ths = table.tHead.rows[0].cells, col = -1;
    for (var i = 0; i < ths.length; i++) if (ths[i].textContent.trim() === 'median MSE') col = i;
    function column() {
      return Array.prototype.map.call(table.tBodies[0].rows, function (r) {
        return parseFloat(r.cells[col].getAttribute('data-v')); });
    }
    out.before = column();
    ths[col].dispatchEvent(new MouseEvent('click', {bubbles: true}));
    out.asc = column();
    out.ascClass = ths[col].className;
    ths[col].dispatchEvent(new MouseEvent('click', {bubbles: true}));
    out.desc = column();
    var model = -1;
    for (var j = 0; j < ths.length; j++) if (ths[j].textContent.trim() === 'model') model = j;
    ths[model].dispatchEvent(new MouseEvent('click', {bubbles: true}));
    out.models = Array.prototype.map.call(table.tBodies[0].rows, function (r) {
      return r.cells[model].textContent; });
    var imgs = document.images;
    out.images = imgs.length;
    out.decoded = Array.prototype.filter.call(imgs, function (im) {
      return im.complete && im.naturalWidth > 100 && im.naturalHeight > 100; }).length;
  } catch (e) { out.error = String(e); }
  var pre = document.createElement('pre');
  pre.id = 'probe';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>
"""


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (make test installs it)")
def test_index_html_sorts_and_renders_in_chromium(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bench, results = make_results(tmp_path)
    monkeypatch.setenv("DYNFM_BENCHMARK", str(bench))
    res = build_leaderboard(results, tmp_path / "leaderboard", current_sha=toy_sha)
    page = (res.out / "index.html").read_text()
    probe = tmp_path / "probe.html"
    probe.write_text(page.replace("</body>", PROBE + "</body>"))
    profile = tmp_path / "profile"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--disable-extensions",
        "--disable-dev-shm-usage",
        f"--user-data-dir={profile}",
        "--virtual-time-budget=5000",
        "--dump-dom",
        probe.as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, f"no probe output; chromium rc={proc.returncode}, stderr tail: {proc.stderr[-2000:]}"
    out = json.loads(html.unescape(m.group(1)))
    assert "error" not in out, out["error"]
    assert len(out["asc"]) == 10
    assert out["asc"] == sorted(out["asc"]) and out["asc"] != out["before"]
    assert out["desc"] == sorted(out["asc"], reverse=True)
    assert out["ascClass"] == "asc"
    assert out["models"] == sorted(out["models"], key=str.lower)
    assert out["images"] == 6 and out["decoded"] == 6
