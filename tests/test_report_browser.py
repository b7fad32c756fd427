"""The HTML report in a real headless browser (Debian chromium, installed by .ci/run).

A copy of report.html with a probe script appended is loaded from a local
HTTP server; after the load event the probe records every <img> that did not
decode and every resource the page fetched that is not a data URI (a
self-contained report fetches none). A third test shows that the probe
catches a corrupt image, a missing file and a fetched file. A screenshot of the report itself is
taken too (set SUPPORTLESS_SCREENSHOT_DIR to keep it).
"""

from __future__ import annotations

import functools
import html
import http.server
import json
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path

import pytest

from supportless.experiments import report
from conftest import CHROMIUM_HINT, chromium_executable, missing
from test_report import make_run

PROBE = """
<script>
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  const broken = images.filter((i) => !(i.complete && i.naturalWidth > 0)).map((i) => i.alt);
  const fetched = performance.getEntriesByType("resource").map((e) => e.name).filter((n) => !n.startsWith("data:"));
  const out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({images: images.length, broken: broken, fetched: fetched});
  document.body.appendChild(out);
});
</script>
"""


def chromium() -> str:
    """The browser's executable; skip without one (fail with CI=true)."""
    path = chromium_executable()
    if path is None:
        missing(CHROMIUM_HINT)
    return path


def browser(executable: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    flags = [
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
        f"--user-data-dir={profile}",
    ]
    return subprocess.run([executable, *flags, *args], capture_output=True, text=True, timeout=120)


@pytest.fixture
def serve(tmp_path):
    """Serve a folder over HTTP on localhost, so that the page's every fetch is visible
    to the Resource Timing API (file:// loads are not); yields a URL maker."""
    servers = []

    def url(folder: Path, name: str) -> str:
        handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(folder))
        handler.log_message = lambda *args: None
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_address[1]}/{name}"

    yield url
    for server in servers:
        server.shutdown()
        server.server_close()


@pytest.fixture
def written(tmp_path):
    sweep = tmp_path / "sweep"
    make_run(sweep / "0", optimizer="pso", seed=0, objective=1.0, reduction=0.3, hausdorff=0.02)
    make_run(sweep / "1", optimizer="pso", seed=1, objective=2.0, reduction=0.4, hausdorff=0.03)
    make_run(sweep / "2", optimizer="bobyqa", seed=0, objective=4.0, reduction=0.1, hausdorff=0.01, mesh="cantilever")
    (sweep / "3" / ".hydra").mkdir(parents=True)
    (sweep / "3" / "error.json").write_text(json.dumps({"status": "failed", "error": "forced failure"}))
    return report.write_report([sweep], tmp_path / "report")


def test_report_loads_in_chromium_with_every_image_decoded(written, tmp_path, serve):
    executable = chromium()
    page = written.files["html"]
    probe = page.with_name("probe.html")
    probe.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    done = browser(executable, tmp_path / "profile", "--virtual-time-budget=10000", "--dump-dom", serve(probe.parent, probe.name))
    match = re.search(r'<pre id="probe">(.*?)</pre>', done.stdout, re.S)
    assert match, f"the probe did not run; chromium said: {done.stderr[-2000:]}"
    found = json.loads(html.unescape(match.group(1)))
    expected = len(re.findall(r"<img ", page.read_text()))
    assert found["images"] == expected >= 3 + 2 * 2  # three plots; before/after of the best run of each mesh
    assert found["broken"] == []
    assert found["fetched"] == []
    assert "forced failure" in done.stdout


def test_report_screenshot(written, tmp_path):
    import matplotlib.image

    executable = chromium()
    shot = tmp_path / "report.png"
    done = browser(executable, tmp_path / "profile", "--window-size=1280,2400", f"--screenshot={shot}", written.files["html"].as_uri())
    assert shot.is_file(), done.stderr[-2000:]
    pixels = matplotlib.image.imread(shot)
    assert pixels.shape[:2] == (2400, 1280)
    assert pixels[..., :3].std() > 0.05  # not a blank page
    keep = os.environ.get("SUPPORTLESS_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(keep) / "report.png")


def test_probe_detects_a_broken_and_a_missing_image(tmp_path, serve):
    """The probe itself: a corrupt data URI and a missing file are broken; a file is fetched."""
    from test_report import tiny_png

    executable = chromium()
    (tmp_path / "present.png").write_bytes(tiny_png("blue"))
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><body><img alt="corrupt" src="data:image/png;base64,AAAA">'
        '<img alt="missing" src="missing.png"><img alt="present" src="present.png">' + PROBE + "</body></html>"
    )
    done = browser(executable, tmp_path / "profile", "--virtual-time-budget=10000", "--dump-dom", serve(tmp_path, page.name))
    found = json.loads(html.unescape(re.search(r'<pre id="probe">(.*?)</pre>', done.stdout, re.S).group(1)))
    assert sorted(found["broken"]) == ["corrupt", "missing"]
    assert any(name.endswith("present.png") for name in found["fetched"])
    assert any(name.endswith("missing.png") for name in found["fetched"])


def test_the_comparison_line_reads_in_a_real_browser(tmp_path, serve):
    """Issue 27: two configurations over two meshes and three seeds; the rendered page (not the
    HTML source) holds the comparison table and the one-line verdict a reader acts on."""
    from test_report import compared_sweep

    executable = chromium()
    written = report.write_report([compared_sweep(tmp_path / "sweep")], tmp_path / "report")
    page = written.files["html"]
    done = browser(executable, tmp_path / "profile", "--virtual-time-budget=10000", "--dump-dom", serve(page.parent, page.name))
    text = re.sub(r"<[^>]+>", " ", done.stdout)
    text = " ".join(html.unescape(text).split())
    assert "Comparison" in text, done.stderr[-2000:]
    assert re.search(r"optimizer=pso needs 11\.0 points less support than optimizer=bobyqa on the same 6 mesh/seed pairs "
                     r"\(95 % interval [\d.]+ to [\d.]+\): larger than the noise", text)
