"""Opens a flowtwin web viewer in headless Chromium and checks that it shows the live twin.

    python3 tests/browser/view_twin.py URL SCREENSHOT.png [--seconds S] [--viewport WxH]

Loads URL (flowtwin's `--serve-web` page) with Debian's chromium through Playwright, waits for the
viewer's Wasm to start, gives it S seconds to receive the stream (and up to a minute more, looking every
2 s, when the mesh is not on screen yet), takes a screenshot and checks it:
the viewer did not crash, and the height-coloured mesh is on screen (viridis' dark end, the colour of
the belt under a thin load, covers a good part of the picture). Prints one JSON line with what it saw;
exits 1 when a check fails.

The page is WxH CSS pixels (default 1600x900). SwiftShader draws every pixel on the CPU and the
viewer ingests the stream between frames, so a smaller page keeps a heavier stream (several
conveyors) within what two cores can show in the seconds given.

The viewer draws with WebGL2 on SwiftShader here (WebGPU crashes it in headless Chromium), so the
page is opened with `renderer=webgl`.
"""

import json
import sys
import time
from urllib.parse import urlencode, urlparse, parse_qsl, urlunparse

from playwright.sync_api import sync_playwright

FLAGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def with_webgl(url):
    u = urlparse(url)
    q = dict(parse_qsl(u.query))
    q.setdefault("renderer", "webgl")
    return urlunparse(u._replace(query=urlencode(q)))


def mesh_share(png_path):
    """Share of the picture in viridis' low end (the belt's mesh under a thin load)."""
    from PIL import Image

    img = Image.open(png_path).convert("RGB")
    img = img.resize((img.width // 4, img.height // 4))
    px = list(img.get_flattened_data()) if hasattr(img, "get_flattened_data") else list(img.getdata())
    # viridis(0..0.2): (68,1,84) .. (65,68,135): blue > red > green, and clearly coloured.
    def low_viridis(p):
        r, g, b = p
        return 40 <= r <= 90 and g <= 80 and 70 <= b <= 150 and b - g >= 40
    return sum(1 for p in px if low_viridis(p)) / len(px)


def main():
    args = sys.argv[1:]
    seconds = 25.0
    if "--seconds" in args:
        i = args.index("--seconds")
        seconds = float(args[i + 1])
        del args[i : i + 2]
    width, height = 1600, 900
    if "--viewport" in args:
        i = args.index("--viewport")
        width, height = (int(v) for v in args[i + 1].lower().split("x"))
        del args[i : i + 2]
    url, shot = args
    console = []
    seen = {"url": with_webgl(url)}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        page = browser.new_page(viewport={"width": width, "height": height})
        page.on("console", lambda m: console.append(f"{m.type}: {m.text}"))
        page.goto(seen["url"], wait_until="load", timeout=60_000)
        started = time.time()
        text = ""
        # The page reads "Loading…" until the Wasm app runs (about 10 s to compile on 2 cores).
        while time.time() - started < 120:
            text = page.evaluate("document.body.innerText")
            if "crashed" in text.lower():
                break
            if "Loading" not in text:
                break
            time.sleep(0.5)
        seen["started_s"] = round(time.time() - started, 1)
        time.sleep(seconds)
        # A slow start (the Wasm still compiling on a busy machine) gets up to a minute more, looked at
        # every 2 s; the check is the same.
        deadline = time.time() + 60
        while True:
            text = page.evaluate("document.body.innerText")
            page.screenshot(path=shot, timeout=120_000)
            if mesh_share(shot) >= 0.02 or "crashed" in text.lower() or time.time() > deadline:
                break
            time.sleep(2)
        seen["waited_s"] = round(time.time() - started, 1)
        seen["final_url"] = page.url
        browser.close()
    seen["crashed"] = "crashed" in text.lower()
    seen["mesh_share"] = round(mesh_share(shot), 4)
    # The viewer reaches for analytics and fonts on the internet, which is not there: expected.
    offline = ("ERR_NAME_NOT_RESOLVED", "Failed to fetch")
    seen["errors"] = [c[:200] for c in console if c.startswith("error") and not any(o in c for o in offline)][:10]
    ok = not seen["crashed"] and seen["mesh_share"] >= 0.02
    seen["ok"] = ok
    print(json.dumps(seen))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
