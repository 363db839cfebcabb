"""Load the FRAME service with N concurrent clients on loopback and print throughput, p50, p99 and errors.

Not a unit test: a bounded load run (at most ``--requests`` requests and ``--duration`` seconds), loopback only.
Every request is a ``POST /v1/query`` cycling over the memory's scenes and a fixed set of query texts (so neither
the decomposition cache nor the answer path sees one repeated request).

    # start a service, load it, stop it (the service gets --workers processes):
    python scripts/bench_service.py --memory runs/small/memory.db --probes runs/small/probes-vis --workers 2 \\
        --clients 16 --duration 10 --tool wrk
    # or load a service that already runs:
    python scripts/bench_service.py --url http://127.0.0.1:8000 --clients 16 --requests 20000 --tool python

``--tool wrk`` drives Debian's ``wrk`` (C, one thread per core: the figure the issue asks for) with a Lua script that
cycles the bodies; ``--tool python`` is a lean asyncio client (raw HTTP/1.1 keep-alive), for machines without wrk
(on 2 cores it takes CPU from the server, so it reads lower). ``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

QUERIES = [
    "a wooden table, preferably not metal",
    "the tall metal storage furniture",
    "a chair upholstered in fabric",
    "a large sofa",
    "a small lamp",
    "a glass table",
    "a leather armchair",
    "a wooden bed",
    "a metal cabinet, not glossy",
    "a potted plant",
    "a white wooden shelf",
    "a soft seat that is not leather",
]


def _loopback(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    host = parts.hostname or ""
    if host not in ("127.0.0.1", "localhost", "::1") and not host.startswith("127."):
        raise SystemExit(f"Error: the load command runs on loopback only; {url!r} is not (use http://127.0.0.1:PORT).")
    return host, parts.port or 80


def _get(url: str, token: str | None) -> Any:
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    with urllib.request.urlopen(req, timeout=10) as r:  # loopback only (checked)
        return json.loads(r.read())


def _bodies(url: str, token: str | None, top_k: int) -> list[bytes]:
    scenes = [s["scene_id"] for s in _get(url + "/v1/scenes", token)["scenes"]]
    if not scenes:
        raise SystemExit("Error: the memory has no scene to query.")
    return [json.dumps({"scene_id": s, "query": q, "top_k": top_k}).encode() for s in scenes for q in QUERIES]


def _percentile(sorted_ms: list[float], p: float) -> float:
    if not sorted_ms:
        return float("nan")
    k = min(len(sorted_ms) - 1, max(0, round(p / 100 * (len(sorted_ms) - 1))))
    return sorted_ms[k]


async def _client(host: str, port: int, head: bytes, bodies: list[bytes], start: int, stop: float,
                  budget: list[int], lat: list[float], errors: list[int]) -> None:
    reader, writer = await asyncio.open_connection(host, port)
    i = start
    try:
        while budget[0] > 0 and time.perf_counter() < stop:
            budget[0] -= 1
            body = bodies[i % len(bodies)]
            i += 1
            t0 = time.perf_counter()
            writer.write(head + str(len(body)).encode() + b"\r\n\r\n" + body)
            status_line = await reader.readline()
            length = 0
            while True:
                line = await reader.readline()
                if line in (b"\r\n", b""):
                    break
                if line[:15].lower() == b"content-length:":
                    length = int(line[15:])
            await reader.readexactly(length)
            lat.append((time.perf_counter() - t0) * 1e3)
            if not status_line.startswith(b"HTTP/1.1 2"):
                errors[0] += 1
    except (OSError, asyncio.IncompleteReadError):
        errors[0] += 1
    finally:
        writer.close()


def run_python(url: str, bodies: list[bytes], clients: int, requests: int, duration: float,
               token: str | None) -> dict[str, Any]:
    """The asyncio client: ``clients`` keep-alive connections until ``requests`` or ``duration`` is reached."""
    host, port = _loopback(url)
    auth = f"Authorization: Bearer {token}\r\n" if token else ""
    head = (f"POST /v1/query HTTP/1.1\r\nHost: {host}:{port}\r\n{auth}Content-Type: application/json\r\n"
            "Content-Length: ").encode()
    lat: list[float] = []
    errors = [0]
    budget = [requests]

    async def main() -> float:
        t0 = time.perf_counter()
        stop = t0 + duration
        await asyncio.gather(*(_client(host, port, head, bodies, k * 7, stop, budget, lat, errors)
                               for k in range(clients)))
        return time.perf_counter() - t0

    wall = asyncio.run(main())
    lat.sort()
    return {"tool": "python", "clients": clients, "requests": len(lat), "seconds": round(wall, 2),
            "throughput_rps": round(len(lat) / wall, 1), "p50_ms": round(_percentile(lat, 50), 2),
            "p99_ms": round(_percentile(lat, 99), 2), "errors": errors[0]}


_WRK_LUA = """
local bodies = {BODIES}
local n = 0
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
{AUTH}
request = function()
  n = n + 1
  return wrk.format(nil, "/v1/query", nil, bodies[(n % #bodies) + 1])
end
"""


def _ms(text: str) -> float:
    m = re.match(r"([\d.]+)(us|ms|s)", text)
    if not m:
        return float("nan")
    v = float(m.group(1))
    return v / 1000 if m.group(2) == "us" else v * 1000 if m.group(2) == "s" else v


def run_wrk(url: str, bodies: list[bytes], clients: int, duration: float, token: str | None,
            threads: int) -> dict[str, Any]:
    """Debian's ``wrk`` with ``clients`` connections for ``duration`` seconds, bodies cycled by a Lua script."""
    _loopback(url)
    wrk = shutil.which("wrk")
    if wrk is None:
        raise SystemExit("Error: wrk is not installed (apt-get install wrk), or use --tool python.")
    lua = _WRK_LUA.replace("{BODIES}", "{" + ",".join(json.dumps(b.decode()) for b in bodies) + "}")
    lua = lua.replace("{AUTH}", f'wrk.headers["Authorization"] = "Bearer {token}"' if token else "")
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as f:
        f.write(lua)
    try:
        out = subprocess.run([wrk, "-t", str(threads), "-c", str(clients), "-d", f"{max(1, round(duration))}s",
                              "--latency", "-s", f.name, url], capture_output=True, text=True, timeout=duration + 60,
                             check=True).stdout
    finally:
        os.unlink(f.name)
    pct = dict(re.findall(r"^\s+(\d+)%\s+(\S+)", out, re.M))
    rps = re.search(r"Requests/sec:\s+([\d.]+)", out)
    total = re.search(r"(\d+) requests in ([\d.]+\w+)", out)
    non2xx = re.search(r"Non-2xx or 3xx responses: (\d+)", out)
    sock = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", out)
    errors = (int(non2xx.group(1)) if non2xx else 0) + (sum(int(x) for x in sock.groups()) if sock else 0)
    return {"tool": "wrk", "clients": clients, "threads": threads, "requests": int(total.group(1)) if total else 0,
            "seconds": round(duration, 2), "throughput_rps": float(rps.group(1)) if rps else 0.0,
            "p50_ms": round(_ms(pct.get("50", "")), 2), "p99_ms": round(_ms(pct.get("99", "")), 2),
            "errors": errors, "raw": out}


def _group_cpu_s(pgid: int) -> float:
    """CPU seconds (user + system) used so far by the processes of group ``pgid`` (the server and its workers)."""
    total = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:  # field 5 of stat: the process group
            total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15)
    return total / os.sysconf("SC_CLK_TCK")


def _start_server(args: argparse.Namespace) -> subprocess.Popen[bytes]:
    port = _loopback(args.url)[1]
    cmd = [sys.executable, "-m", "frame_retrieval.cli.main", "serve", "--memory", args.memory, "--probes", args.probes,
           "--port", str(port), "--workers", str(args.workers), "--log-level", "warning"]
    if args.token:
        cmd += ["--token", args.token]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        try:
            health = _get(args.url + "/v1/health", args.token)
            if health.get("status") == "ok":
                return proc
        except OSError:
            pass
        if proc.poll() is not None:
            raise SystemExit(f"Error: the service exited with code {proc.returncode}.")
        time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGTERM)
    raise SystemExit("Error: the service did not answer /v1/health within 300 s.")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--url", default="http://127.0.0.1:8765", help="The service (loopback only).")
    p.add_argument("--memory", help="Start `frame serve` on this memory first (and stop it at the end).")
    p.add_argument("--probes", help="With --memory: the probe directory.")
    p.add_argument("--workers", type=int, default=2, help="With --memory: server processes.")
    p.add_argument("--token", default=os.environ.get("FRAME_SERVICE_TOKEN"), help="Bearer token, if the service has one.")
    p.add_argument("--clients", type=int, default=16, help="Concurrent connections.")
    p.add_argument("--requests", type=int, default=50_000, help="At most this many requests (python tool).")
    p.add_argument("--duration", type=float, default=10.0, help="At most this many seconds.")
    p.add_argument("--warmup", type=float, default=2.0, help="Seconds of load before measuring.")
    p.add_argument("--top-k", type=int, default=5)
    p.add_argument("--tool", choices=("wrk", "python"), default="wrk" if shutil.which("wrk") else "python")
    p.add_argument("--threads", type=int, default=2, help="wrk threads.")
    p.add_argument("--json", action="store_true", help="Print one JSON object.")
    args = p.parse_args(argv)
    if not 1 <= args.clients <= 1024 or not 0 < args.duration <= 600 or not 1 <= args.requests <= 10_000_000:
        raise SystemExit("Error: --clients 1..1024, --duration 0..600 s, --requests 1..10,000,000.")
    _loopback(args.url)
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else None
    proc = _start_server(args) if args.memory else None
    try:
        bodies = _bodies(args.url, args.token, args.top_k)
        if args.warmup > 0:
            run_python(args.url, bodies, min(args.clients, 4), args.requests, args.warmup, args.token)
        cpu0 = _group_cpu_s(proc.pid) if proc is not None else None
        if args.tool == "wrk":
            res = run_wrk(args.url, bodies, args.clients, args.duration, args.token, args.threads)
        else:
            res = run_python(args.url, bodies, args.clients, args.requests, args.duration, args.token)
        if proc is not None and cpu0 is not None and res["requests"]:
            res["server_cpu_ms_per_request"] = round((_group_cpu_s(proc.pid) - cpu0) * 1e3 / res["requests"], 3)
    finally:
        if proc is not None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(30)
    res["n_bodies"] = len(bodies)
    res["load_before"] = load
    if args.json:
        print(json.dumps({k: v for k, v in res.items() if k != "raw"}))
    else:
        print(f"{res['tool']}: {res['clients']} clients, {res['requests']} requests in {res['seconds']} s: "
              f"{res['throughput_rps']:,.0f} queries/s, p50 {res['p50_ms']} ms, p99 {res['p99_ms']} ms, "
              f"errors {res['errors']} ({len(bodies)} distinct bodies)"
              + (f"; server CPU {res['server_cpu_ms_per_request']} ms per request"
                 if "server_cpu_ms_per_request" in res else "") + f"; load average before {res['load_before']}")
    return 0 if res["errors"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
