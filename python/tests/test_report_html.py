"""report.html in a real browser: headless Chromium renders the main job's page, every
resource is inline (nothing to load), the screenshot is not blank, and the page's text holds
the manoeuvre table's numbers exactly as report.json prints them."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import tempfile
import zlib

import pytest

FIXTURE = "fixtures/sim/leo-burns-1m.csv"  # the README's main job
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("chromium is missing: scripts/test installs Debian's chromium package")
    return exe


def browse(page, *args) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [chromium(), *FLAGS, f"--user-data-dir={profile}", *args, page.as_uri()],
            capture_output=True, text=True, timeout=120,
        )


def png_pixels(data: bytes):
    """(width, height, rows of RGB(A) bytes) of an 8-bit RGB or RGBA PNG."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, width = 8, b"", 0
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            width, height, depth, color = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and color in (2, 6), (depth, color)
            bpp = 3 if color == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = width * bpp
    rows, prev = [], bytearray(stride)
    for y in range(height):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return width, height, bpp, rows


def test_report_html_renders_whole_in_chromium(root, cli, tmp_path):
    out = tmp_path / "leo-burns"
    cli("analyze", root / FIXTURE, "--out", out, "--quiet")
    page = out / "report.html"
    html = page.read_text()
    # Self-contained: no script, stylesheet, image or frame to fetch (the SVGs' xmlns is a
    # name, not a resource).
    for tag in ["<script", "<link", "<img", "<iframe", "src=", "url("]:
        assert tag not in html, tag
    dom = browse(page, "--dump-dom")
    assert dom.returncode == 0, dom.stderr
    # Nothing to load in the page as rendered either (headless Chromium does not log a
    # missing resource under --dump-dom, so the rendered DOM itself is searched).
    for tag in ["<script", "<link", "<img", "<iframe", "src=", "url("]:
        assert tag not in dom.stdout, tag
    # The manoeuvre numbers as report.json prints them (parse_float keeps the text).
    report = json.loads((out / "report.json").read_text(), parse_float=str)
    assert len(report["manoeuvres"]) == 3
    for m in report["manoeuvres"]:
        for key in ["start_epoch", "stop_epoch", "duration_s", "delta_v_km_s", "sigma_delta_v_km_s",
                    "p_value"]:
            assert f">{m[key]}<" in dom.stdout, (key, m[key])
    shot = tmp_path / "page.png"
    r = browse(page, f"--screenshot={shot}", "--window-size=1200,2400")
    assert r.returncode == 0 and shot.is_file(), r.stderr
    width, height, bpp, rows = png_pixels(shot.read_bytes())
    assert (width, height) == (1200, 2400)
    # Not blank: text, tables and plots darken far more than 1 % of the pixels.
    dark = sum(1 for row in rows[::4] for i in range(0, len(row), bpp * 4) if sum(row[i:i + 3]) < 600)
    total = len(rows[::4]) * (width // 4)
    assert dark > 0.01 * total, (dark, total)


def test_screen_page_renders_whole_in_chromium(root, cli, tmp_path):
    # screen's page: the verdict per candidate and its worst ratio as the JSON report prints
    # it, the demand-against-capability plots drawn, nothing to load.
    page, report = tmp_path / "screen.html", tmp_path / "screen.json"
    r = cli("screen", root / "fixtures/control/leo-log-spiral.toml",
            root / "fixtures/control/circle-hold-j2.toml",
            "--capability", root / "fixtures/capability/ion-engine.toml",
            "--html", page, "--out", report, check=False)
    assert r.returncode == 1, r.stderr  # both infeasible for a 0.1 N engine
    dom = browse(page, "--dump-dom")
    assert dom.returncode == 0, dom.stderr
    for tag in ["<script", "<link", "<img", "<iframe", "src=", "url("]:
        assert tag not in dom.stdout, tag
    data = json.loads(report.read_text(), parse_float=str)
    for c in data["candidates"]:
        assert f">{c['name']}<" in dom.stdout and f">{c['margin']}<" in dom.stdout, c["name"]
    assert dom.stdout.count("<svg") == 2
    shot = tmp_path / "screen.png"
    r = browse(page, f"--screenshot={shot}", "--window-size=1100,1800")
    assert r.returncode == 0 and shot.is_file(), r.stderr
    width, height, bpp, rows = png_pixels(shot.read_bytes())
    dark = sum(1 for row in rows[::4] for i in range(0, len(row), bpp * 4) if sum(row[i:i + 3]) < 600)
    assert dark > 0.01 * len(rows[::4]) * (width // 4), dark
