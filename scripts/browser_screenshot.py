#!/usr/bin/env python3
"""Opens a URL in headless Chromium through ChromeDriver (WebDriver over plain HTTP, the
standard library only) and saves screenshots until the page shows enough pixels of each
wanted colour, or a deadline passes. Used by vril's web viewer test; handy for README
shots.

    browser_screenshot.py URL OUT.png [--want R,G,B:COUNT]... [--tolerance 30]
                          [--timeout 120] [--size 1280,720]

Prints one JSON line: the matching pixels per wanted colour, the seconds waited, whether
every condition was met. Exits 0 when they were, 1 when the deadline passed (OUT.png then
holds the last screenshot), 2 on a usage or browser error.
"""

import argparse
import base64
import io
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

from PIL import Image


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(base, method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        base + path, data=data, method=method, headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(req, timeout=120) as r:
        return json.loads(r.read())["value"]


def matching(png, rgb, tol):
    im = Image.open(io.BytesIO(png)).convert("RGB")
    r, g, b = rgb
    data = im.get_flattened_data() if hasattr(im, "get_flattened_data") else im.getdata()
    return sum(
        1
        for p in data
        if abs(p[0] - r) <= tol and abs(p[1] - g) <= tol and abs(p[2] - b) <= tol
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--want", action="append", default=[])
    ap.add_argument("--tolerance", type=int, default=30)
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--size", default="1280,720")
    a = ap.parse_args()
    wants = []
    for w in a.want:
        colour, count = w.split(":")
        wants.append(([int(c) for c in colour.split(",")], int(count)))
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not chromium or not driver:
        print("needs Debian's chromium and chromium-driver", file=sys.stderr)
        return 2
    port = free_port()
    proc = subprocess.Popen(
        [driver, f"--port={port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    profile = tempfile.mkdtemp(prefix="vril-chromium-")
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(100):
            try:
                call(base, "GET", "/status")
                break
            except OSError:
                time.sleep(0.1)
        args = [
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--disable-quic",
            "--disable-dev-shm-usage",
            f"--window-size={a.size}",
            f"--user-data-dir={profile}",
        ]
        session = call(
            base,
            "POST",
            "/session",
            {
                "capabilities": {
                    "alwaysMatch": {
                        "browserName": "chrome",
                        "goog:chromeOptions": {"binary": chromium, "args": args},
                    }
                }
            },
        )["sessionId"]
        call(base, "POST", f"/session/{session}/url", {"url": a.url})
        start = time.monotonic()
        while True:
            png = base64.b64decode(call(base, "GET", f"/session/{session}/screenshot"))
            with open(a.out, "wb") as f:
                f.write(png)
            counts = [matching(png, rgb, a.tolerance) for rgb, _ in wants]
            waited = time.monotonic() - start
            ok = all(n >= want for n, (_, want) in zip(counts, wants))
            if ok or waited > a.timeout:
                print(
                    json.dumps(
                        {"matching_pixels": counts, "seconds": round(waited, 1), "met": ok}
                    )
                )
                call(base, "DELETE", f"/session/{session}")
                return 0 if ok else 1
            time.sleep(2.0)
    except OSError as e:
        print(f"the browser: {e}", file=sys.stderr)
        return 2
    finally:
        proc.terminate()
        proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
