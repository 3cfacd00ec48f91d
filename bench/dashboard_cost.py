"""What the live dashboard costs the learner, in one run of the main command.

    python3 bench/dashboard_cost.py [CONFIG] [--warmup S] [--window S] [--pairs N] [--client browser|sse]

Starts `learner --config CONFIG --local-actors 2` with the dashboard on, lets it warm up, then
alternates windows with the page closed and open (headless Chromium showing the dashboard, its
player animating, on the same machine, as on a laptop): closed, open, closed, open, ... Each
window's updates/s and env steps/s are read from /api/status at its ends (counters, not the
smoothed rates). `--client sse` opens the page's data streams only (the events stream and the
curves every 10 s, what the page asks for, without drawing), to tell the server's share of the
cost from the browser's. Prints one JSON line: the median of each figure per condition, their ratio
(open / closed), and the CPU seconds per second the browser and the learner process used.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pids):
    """utime + stime of these processes and their live children (Chromium is several)."""
    total = 0.0
    seen = set()
    todo = list(pids)
    while todo:
        pid = todo.pop()
        if pid in seen:
            continue
        seen.add(pid)
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / TICK
            with open(f"/proc/{pid}/task/{pid}/children") as f:
                todo += [int(c) for c in f.read().split()]
        except (FileNotFoundError, ProcessLookupError, IndexError):
            pass
    return total


def status(dashboard):
    with urllib.request.urlopen(dashboard + "/api/status", timeout=10) as r:
        return json.load(r)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default="assets/configs/default.toml")
    ap.add_argument("--warmup", type=float, default=60)
    ap.add_argument("--window", type=float, default=40)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--client", choices=["browser", "sse"], default="browser")
    a = ap.parse_args()
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        sys.exit("no chromium on PATH: run tests/setup.sh")
    run = tempfile.mkdtemp(prefix="tgpo-dash-")
    learner = subprocess.Popen(
        [os.path.join(ROOT, "target/release/learner"), "--config", a.config, "--local-actors", "2",
         "--run-dir", os.path.join(run, "run"), "--addr", "127.0.0.1:0", "--metrics-addr", "",
         "--web-addr", "127.0.0.1:0", "--seed", str(os.getpid() % 1000)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=open(os.path.join(run, "learner.err"), "w"), text=True)
    browser = None
    try:
        # "learner listening on ADDR (metrics ADDR, dashboard URL, run dir DIR)"
        words = learner.stdout.readline().split()
        if len(words) < 8 or words[6] != "dashboard":
            sys.exit(f"unexpected first line {words}; see {run}/learner.err")
        dashboard = words[7].rstrip(",").rstrip("/")
        time.sleep(a.warmup)  # the warm-up is a duration by design, not a wait for an event
        rows = {"closed": [], "open": []}
        for _ in range(a.pairs):
            for cond in ("closed", "open"):
                if cond == "open":
                    profile = tempfile.mkdtemp(dir=run)
                    sse = ("import sys, time, urllib.request\n"
                           "u = sys.argv[1]\n"
                           "ev = urllib.request.urlopen(u + '/api/events')\n"
                           "t = 0\n"
                           "while ev.readline():\n"
                           "    if time.time() - t > 10:\n"
                           "        t = time.time(); urllib.request.urlopen(u + '/api/curves').read()\n")
                    browser = subprocess.Popen([sys.executable, "-c", sse, dashboard]) if a.client == "sse" else subprocess.Popen(
                        [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         f"--user-data-dir={profile}", "--window-size=1400,1100",
                         dashboard + "/"],
                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                    time.sleep(5)  # let the page load before the window opens
                s0, t0 = status(dashboard), time.time()
                c0 = cpu_seconds([learner.pid])
                b0 = cpu_seconds([browser.pid]) if browser else 0.0
                time.sleep(a.window)
                s1, t1 = status(dashboard), time.time()
                b1 = cpu_seconds([browser.pid]) if browser else 0.0
                c1 = cpu_seconds([learner.pid])
                dt = t1 - t0
                rows[cond].append({
                    "updates_per_s": (s1["updates"] - s0["updates"]) / dt,
                    "env_steps_per_s": (s1["env_steps"] - s0["env_steps"]) / dt,
                    "learner_tree_cpu": (c1 - c0) / dt,
                    "browser_cpu": (b1 - b0) / dt,
                })
                print(cond, json.dumps(rows[cond][-1]), file=sys.stderr)
                if browser:
                    browser.kill()
                    browser.wait()
                    browser = None
        med = {c: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for c, rs in rows.items()}
        out = {
            "client": a.client, "pairs": a.pairs, "window_s": a.window,
            "closed": {k: round(v, 2) for k, v in med["closed"].items()},
            "open": {k: round(v, 2) for k, v in med["open"].items()},
            "updates_ratio": round(med["open"]["updates_per_s"] / med["closed"]["updates_per_s"], 3),
            "env_steps_ratio": round(med["open"]["env_steps_per_s"] / med["closed"]["env_steps_per_s"], 3),
        }
        print(json.dumps(out))
    finally:
        if browser:
            browser.kill()
        learner.terminate()
        learner.wait()
        shutil.rmtree(run, ignore_errors=True)


if __name__ == "__main__":
    main()
