"""Loads tgpo's dashboard in headless Chromium (Debian's package) over the DevTools protocol
and reports what the rendered page shows, as JSON on stdout:

    python3 tests/python/browser_check.py URL SCREENSHOT.png

`first`: the live figures once they have arrived and the player has frames; `second`: the same
once the figures and the player's frame have changed; `errors`: the page's script errors.
Waits at most 90 s for each.
"""

import base64
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

import websocket  # websocket-client

READ = """JSON.stringify({
  updates: document.getElementById('updates').textContent,
  episodes: document.getElementById('episodes').textContent,
  updates_per_s: document.getElementById('updates_per_s').textContent,
  actors: document.getElementById('actors').children.length,
  frames: Number(document.getElementById('player').dataset.frames),
  frame: Number(document.getElementById('player').dataset.frame),
  version: document.getElementById('player').dataset.version || null,
  conn: document.getElementById('conn').textContent,
  jump_info: document.getElementById('jump_info').textContent,
})"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(url: str, shot_path: str) -> None:
    exe = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        sys.exit("no chromium on PATH (Debian: apt-get install chromium)")
    port = free_port()
    profile = tempfile.mkdtemp()
    proc = subprocess.Popen(
        [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
         f"--remote-debugging-port={port}", "--remote-allow-origins=*", f"--user-data-dir={profile}",
         "--window-size=1400,1100", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    errors = []
    try:
        deadline = time.time() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    targets = json.load(r)
                page = next(t for t in targets if t.get("type") == "page")
                break
            except Exception:
                if time.time() > deadline:
                    raise
                time.sleep(0.2)
        ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=60, suppress_origin=True)
        ids = iter(range(1, 1 << 30))

        def call(method, **params):
            i = next(ids)
            ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                m = json.loads(ws.recv())
                if m.get("method") == "Runtime.exceptionThrown":
                    errors.append(m["params"]["exceptionDetails"].get("text", "exception"))
                if m.get("method") == "Runtime.consoleAPICalled" and m["params"]["type"] == "error":
                    errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in m["params"]["args"]))
                if m.get("id") == i:
                    if "error" in m:
                        raise RuntimeError(f"{method}: {m['error']}")
                    return m["result"]

        def read():
            # None until the page's elements exist (the expression throws before).
            r = call("Runtime.evaluate", expression=READ, returnByValue=True)
            value = r.get("result", {}).get("value")
            return json.loads(value) if isinstance(value, str) else None

        def wait(cond, what):
            end = time.time() + 90
            while True:
                s = read()
                if s is not None and cond(s):
                    return s
                if time.time() > end:
                    raise TimeoutError(f"{what}: {s}")
                time.sleep(0.25)

        call("Runtime.enable")
        call("Page.enable")
        call("Page.navigate", url=url)
        first = wait(lambda s: s["updates"] not in ("", "–") and s["frames"] > 0, "figures and frames")
        second = wait(lambda s: s["updates"] != first["updates"] and s["frame"] != first["frame"], "changes")
        shot = call("Page.captureScreenshot", format="png")
        with open(shot_path, "wb") as f:
            f.write(base64.b64decode(shot["data"]))
        print(json.dumps({"first": first, "second": second, "errors": errors}))
    finally:
        proc.kill()
        proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
