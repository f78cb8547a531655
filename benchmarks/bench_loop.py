"""Mission loop: replan latency and swarm traffic, SITL and daemon live.

Each case starts `mavplan sitl` and `mavplan replan` as two processes on free 127.0.0.1
ports (real UDP MAVLink, the SITL in real time at a speed-up, no lockstep; docs/loop.md),
lets the fleet fly, stops both by PID and reads the daemon's `--report` JSON. The daemon
runs through this module (`python -m benchmarks.bench_loop daemon OUT ARGS...` is
`mavplan ARGS...` with two counters added, written to OUT), so that:

- replan latency, per replan that uploaded: from the first observation that made the
  agent's belief dirty (as the agent read it) to the new mission accepted by the vehicle
  (upload done, DO_SET_MISSION_CURRENT acknowledged). It is taken from `dirty_since` as
  it was when the replan started; ReplanRecord.latency_ms (report.json) reads it at the
  end, after an observation arriving during the replan may have reset it, and is shown
  too. Split into waiting (behind a replan in progress: coalescing), planning (plan_ms)
  and upload (upload_ms); plan_ms is also given over every replan, uploaded or not.
- swarm traffic per distinct observation: every agent's swarm writes (each goes to the
  9 peers as 9 datagrams), counted by TUNNEL payload_type on SwarmTransport._write:
  observations (relays of own sensor reports, one per report the agent read, and resends
  answering peers' digests) and digests.
- flight health: arrived, marked lost by the daemon versus alive in the SITL, cells
  flown twice (a vehicle turning back to a stale first waypoint), visits the agent filled
  in from its plan without a sensor report (cells whose centre the vehicle did not pass).

`paper` (10 UAVs) flies whole missions; `large` (1024 x 1024, 10 UAVs) runs for a
bounded wall time and reports the replans that happened in it. Numbers: docs/benchmarks.md.
Run: `python -m benchmarks loop` (about 3.5 minutes). BENCH_LOOP_LARGE_S sets the wall time
of the `large` case (default 120), BENCH_LOOP_KEEP=DIR keeps the logs and reports,
BENCH_LOOP_CASES=0,3 runs only those cases (indices into CASES), BENCH_LOOP_TLOGS=1 adds
the daemon's --tlog-dir and --missions-dir (for diagnosis; it costs time). A whole-flight
case that times out gets SIGUSR1 first: the daemon dumps every thread's stack to its log.
"""

from __future__ import annotations

import contextlib
import faulthandler
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavplan.procs import free_port_blocks, stop_process

REPO = Path(__file__).resolve().parents[1]
LARGE_S = float(os.environ.get("BENCH_LOOP_LARGE_S", "120"))
TUNNEL_ID = 385
PAYLOAD_OBSERVATION = 32800      # mavlink_bridge.observations.PAYLOAD_TYPE_OBSERVATION
PAYLOAD_DIGEST = 32811           # mavlink_bridge.lockstep.PAYLOAD_TYPE_DIGEST


@dataclass
class Case:
    label: str
    scenario: str
    planner: list[str]
    speedup: float
    telemetry_cap: float | None     # Hz of simulated time; None: PX4's full rates
    wall_s: float | None = None     # None: the whole flight (--exit-when-done)
    timeout: float = 120.0


CASES = (
    Case("paper --bound 1.2, x20, telemetry 5 Hz", "paper", ["--bound", "1.2"], 20.0, 5.0),
    Case("paper --w 0.5, x20, telemetry 5 Hz", "paper", ["--w", "0.5"], 20.0, 5.0),
    Case("paper --bound 1.2, x20, full telemetry", "paper", ["--bound", "1.2"], 20.0, None,
         timeout=60.0),
    Case(f"large (bound 1.2), x1, telemetry 5 Hz, first {LARGE_S:g} s", "large", [], 1.0,
         5.0, wall_s=LARGE_S),
)


@dataclass
class Run:
    case: Case
    report: dict[str, Any]
    instr: dict[str, Any]           # what _daemon_main counted: swarm, latency_ms
    sitl: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    finished: bool = True
    warnings: list[str] = field(default_factory=list)
    stacks: list[str] = field(default_factory=list)   # innermost frames at a timeout


# ------------------------------------------------------------------ processes


_SITL_STATUS = re.compile(r"alive (\d+)/(\d+) armed (\d+) done (\d+) obs (\d+)")


def _sitl_status(text: str) -> dict[str, int]:
    found = _SITL_STATUS.findall(text)
    if not found:
        return {}
    alive, n, armed, done, obs = (int(x) for x in found[-1])
    return {"alive": alive, "n": n, "armed": armed, "done": done, "obs": obs}


def fly(case: Case, work: Path) -> Run:
    from mission_planner.scenario import load_scenario

    n = len(load_scenario(case.scenario).fleet.uavs)
    base, swarm = free_port_blocks(n)
    report_path, counts_path = work / "report.json", work / "instrumented.json"
    sitl_cmd = [sys.executable, "-m", "mavplan", "sitl", case.scenario, "--base-port",
                str(base), "--speedup", str(case.speedup), "--status-every", "5"]
    if case.telemetry_cap is not None:
        sitl_cmd += ["--telemetry-cap", str(case.telemetry_cap)]
    daemon_cmd = [sys.executable, "-m", "benchmarks.bench_loop", "daemon", str(counts_path),
                  "-v", "replan", case.scenario, "--connect-base", str(base - 40),
                  "--swarm-port", str(swarm), "--report", str(report_path),
                  "--status-every", "5", *case.planner]
    if case.wall_s is None:
        daemon_cmd.append("--exit-when-done")
    if os.environ.get("BENCH_LOOP_TLOGS"):
        daemon_cmd += ["--tlog-dir", str(work / "tlogs"), "--missions-dir", str(work / "missions")]
    finished = True
    with open(work / "sitl.log", "w") as sitl_log, open(work / "replan.log", "w") as d_log:
        sitl = subprocess.Popen(sitl_cmd, stdout=sitl_log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, cwd=REPO)
        daemon: subprocess.Popen[Any] | None = None
        t0 = time.monotonic()
        try:
            daemon = subprocess.Popen(daemon_cmd, stdout=d_log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, cwd=REPO)
            try:
                daemon.wait(timeout=case.wall_s if case.wall_s is not None else case.timeout)
            except subprocess.TimeoutExpired:
                finished = case.wall_s is not None   # a bounded run is meant to time out
                if not finished:   # where is it stuck: every thread's stack into its log
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(daemon.pid, signal.SIGUSR1)
                    time.sleep(0.5)
            wall = time.monotonic() - t0
            # agents finish the replan they are in before they stop: give them time
            stop_process(daemon, grace=60.0)
        finally:
            if daemon is not None:
                stop_process(daemon, grace=60.0)
            stop_process(sitl, grace=10.0)
    if not report_path.exists():
        raise RuntimeError(f"{case.label}: no daemon report (BENCH_LOOP_KEEP=DIR keeps "
                           f"{work / 'replan.log'})")
    log_text = (work / "replan.log").read_text(errors="replace")
    warnings = [ln for ln in log_text.splitlines()
                if " WARNING " in ln or " ERROR " in ln or "Traceback" in ln]
    instr = json.loads(counts_path.read_text()) if counts_path.exists() else {}
    return Run(case, json.loads(report_path.read_text()), instr,
               _sitl_status((work / "sitl.log").read_text(errors="replace")), wall,
               finished, warnings, _innermost_frames(log_text))


def _innermost_frames(log_text: str) -> list[str]:
    """From a faulthandler dump: the most recent frame of each thread, counted."""
    lines = log_text.splitlines()
    frames: dict[str, int] = {}
    for k, ln in enumerate(lines):
        if ln.startswith(("Thread 0x", "Current thread 0x")) and k + 1 < len(lines):
            f = lines[k + 1].strip()
            frames[f] = frames.get(f, 0) + 1
    return [f"{n} x {f}" for f, n in sorted(frames.items(), key=lambda x: -x[1])]


# ------------------------------------------------------------------ statistics


def _pct(xs: list[float]) -> tuple[float, float, float]:
    if not xs:
        return (math.nan, math.nan, math.nan)
    a = np.asarray(xs, dtype=float)
    return float(np.percentile(a, 50)), float(np.percentile(a, 95)), float(a.max())


def latency_stats(report: dict[str, Any], instr: dict[str, Any]) -> dict[str, Any]:
    """Over uploaded replans; `true` latency from the instrumented daemon when available."""
    recs = [r for u in report["uavs"] for r in u["replans"]]
    up: list[tuple[dict[str, Any], float]] = []
    measured = instr.get("latency_ms", {})
    for u in report["uavs"]:
        mine = measured.get(str(u["id"]), [])
        for k, r in enumerate(u["replans"]):
            if r["uploaded"]:
                t = mine[k] if k < len(mine) and mine[k] is not None else r["latency_ms"]
                up.append((r, float(t)))
    return {
        "replans": len(recs), "uploads": len(up), "instrumented": bool(measured),
        "latency": _pct([t for _, t in up]),
        "recorded": _pct([r["latency_ms"] for r, _ in up]),
        "understated": sum(1 for r, t in up if t - r["latency_ms"] > 1.0),
        "wait": _pct([max(t - r["plan_ms"] - r["upload_ms"], 0.0) for r, t in up]),
        "plan_up": _pct([r["plan_ms"] for r, _ in up]),
        "upload": _pct([r["upload_ms"] for r, _ in up]),
        "plan_all": _pct([r["plan_ms"] for r in recs]),
        "failures": sum(u["upload_failures"] for u in report["uavs"]),
        "never_uploaded": sum(1 for u in report["uavs"] if u["replans"]
                              and not any(r["uploaded"] for r in u["replans"])),
    }


def message_stats(report: dict[str, Any], counts: dict[str, dict[str, int]],
                  sitl_obs: int | None) -> dict[str, float]:
    """Per distinct observation (issued by the SITL, else the most any agent holds)."""
    uavs = report["uavs"]
    peers = max(len(uavs) - 1, 1)
    held = max((u["observations_held"] for u in uavs), default=0)
    n_obs = sitl_obs or held
    writes = sum(u["swarm"]["sent_packets"] for u in uavs)
    wbytes = sum(u["swarm"]["sent_bytes"] for u in uavs)
    relays = sum(u["receiver"]["vehicle"]["accepted"] for u in uavs)
    obs_w = sum(c.get("obs_packets", 0) for c in counts.values())
    obs_b = sum(c.get("obs_bytes", 0) for c in counts.values())
    dig_w = sum(c.get("digest_packets", 0) for c in counts.values())
    dig_b = sum(c.get("digest_bytes", 0) for c in counts.values())
    other_w = sum(c.get("other_packets", 0) for c in counts.values())
    per = 1.0 / n_obs if n_obs else math.nan
    relay_b = obs_b * relays / obs_w if obs_w else math.nan   # observations: same size class
    return {
        "observations": float(n_obs), "held_max": float(held), "peers": float(peers),
        "held_min": float(min((u["observations_held"] for u in uavs), default=0)),
        "writes": writes * per, "datagrams": writes * peers * per,
        "bytes": wbytes * peers * per,
        "relay_writes": relays * per, "resend_writes": (obs_w - relays) * per,
        "digest_writes": dig_w * per, "other_writes": other_w * per,
        "relay_bytes": relay_b * peers * per,
        "resend_bytes": (obs_b - relay_b) * peers * per, "digest_bytes": dig_b * peers * per,
        "counted": float(bool(counts)),
        "received_dups": sum(u["receiver"]["swarm"]["duplicates"] for u in uavs) * per,
    }


def flight_stats(report: dict[str, Any], scenario: str) -> dict[str, float]:
    from mission_planner.scenario import load_scenario
    from mission_planner.sweep import l_min

    sc = load_scenario(scenario)
    arrived = lost = revisits = missed = 0
    ratio: list[float] = []
    for u in report["uavs"]:
        cells = [tuple(v["cell"]) for v in u["visits"]]
        arrived += bool(u["done"])
        lost += bool(u["lost"])
        revisits += len(cells) - len(set(cells))
        missed += max(len(cells) - u["receiver"]["vehicle"]["accepted"], 0)
        spec = sc.uav(u["id"])
        if u["done"] and cells:
            flown = sum(math.hypot(a[0] - b[0], a[1] - b[1])
                        for a, b in zip(cells, cells[1:], strict=False))
            ratio.append(flown / l_min(spec.start, spec.goal))
    cell_s = sc.grid.cell_size_m / sc.fleet.speed_mps
    return {"n": float(len(report["uavs"])), "arrived": float(arrived), "lost": float(lost),
            "revisits": float(revisits), "missed": float(missed),
            "ratio_max": max(ratio) if ratio else math.nan,
            "ratio_mean": float(np.mean(ratio)) if ratio else math.nan, "cell_s": cell_s}


def solo_plan_ms(scenario: str, repeats: int = 3) -> tuple[float, float]:
    """One agent's replan alone in this process (no other agent, no I/O): (min, median) ms.

    The baseline for the daemon's plan_ms, where ten agents share one interpreter."""
    from mission_planner import load_scenario, plan_fleet
    from mission_planner.habitat import Belief
    from mission_planner.search import warm_up

    sc = load_scenario(scenario)
    warm_up()
    belief = Belief.from_scenario(sc)
    first = [sc.fleet.uavs[0].id]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan_fleet(sc, belief=belief, uav_ids=first)
        times.append((time.perf_counter() - t0) * 1e3)
    return min(times), float(np.median(times))


# ------------------------------------------------------------------ output


def _ms(t: tuple[float, float, float]) -> str:
    return f"p50 {t[0]:7.1f}  p95 {t[1]:7.1f}  max {t[2]:7.1f} ms"


def print_run(run: Run) -> None:
    c = run.case
    lat = latency_stats(run.report, run.instr)
    fl = flight_stats(run.report, c.scenario)
    partial = c.wall_s is not None
    print(f"-- {c.label}")
    status = ("bounded run: only the replans within it" if partial else
              "whole flight" if run.finished else f"NOT finished in {c.timeout:g} s")
    print(f"   wall {run.wall_s:5.1f} s ({status}); SITL end: {run.sitl or '?'}")
    print(f"   replans {lat['replans']}, uploaded {lat['uploads']} "
          f"({lat['uploads'] / max(lat['replans'], 1):.0%}), upload failures "
          f"{lat['failures']}, agents that never re-uploaded {lat['never_uploaded']}")
    print(f"   latency obs->mission accepted  {_ms(lat['latency'])}")
    if lat["instrumented"]:
        print(f"     as in report.json            {_ms(lat['recorded'])} "
              f"({lat['understated']} of {lat['uploads']} records understated)")
    print(f"     waiting (coalescing)         {_ms(lat['wait'])}")
    print(f"     planning                     {_ms(lat['plan_up'])}")
    print(f"     upload + set current         {_ms(lat['upload'])}")
    print(f"   plan_ms over all replans       {_ms(lat['plan_all'])}")
    cells = lat["latency"][1] / 1e3 * c.speedup / fl["cell_s"]
    print(f"   p95 latency = {cells:.2f} cells of flight at x{c.speedup:g} "
          f"({fl['cell_s']:.2f} s per cell simulated)")
    alive = run.sitl.get("alive")
    print(f"   arrived {fl['arrived']:.0f}/{fl['n']:.0f}, marked lost {fl['lost']:.0f} "
          f"(SITL alive at the end: {alive if alive is not None else '?'}), "
          f"cells flown twice {fl['revisits']:.0f}, visits without a sensor report "
          f"{fl['missed']:.0f}" + ("" if partial else
                                   f", flown / l_min mean {fl['ratio_mean']:.2f} "
                                   f"max {fl['ratio_max']:.2f}"))
    if c.scenario == "paper":
        m = message_stats(run.report, run.instr.get("swarm", {}), run.sitl.get("obs"))
        print(f"   swarm per observation ({m['observations']:.0f} observations issued, "
              f"held by agents {m['held_min']:.0f}..{m['held_max']:.0f}):")
        print(f"     {m['writes']:.2f} messages sent = {m['datagrams']:.1f} UDP datagrams "
              f"(to {m['peers']:.0f} peers), {m['bytes']:.0f} bytes on the wire")
        if m["counted"]:
            print(f"     relays {m['relay_writes']:.2f} msg / ~{m['relay_bytes']:.0f} B, "
                  f"resends {m['resend_writes']:.2f} msg / ~{m['resend_bytes']:.0f} B, "
                  f"digests {m['digest_writes']:.2f} msg / {m['digest_bytes']:.0f} B "
                  f"(other {m['other_writes']:.2f})")
        print(f"     duplicates received {m['received_dups']:.1f} per observation "
              f"(the minimum is 0: one relay reaches every peer)")
    if partial:
        best, med = solo_plan_ms(c.scenario)
        print(f"   one agent's replan alone in one process (same scenario, from the start): "
              f"min {best:.0f} ms, median {med:.0f} ms")
    if run.stacks:
        print("   daemon threads at the timeout (innermost frame):")
        for f in run.stacks[:4]:
            print(f"     {f[:150]}")
    if run.warnings:
        print(f"   daemon log: {len(run.warnings)} WARNING/ERROR lines, e.g.")
        for ln in run.warnings[:3]:
            print(f"     {ln[:150]}")
    print(flush=True)


def run() -> None:
    keep = os.environ.get("BENCH_LOOP_KEEP")
    only = [x for x in os.environ.get("BENCH_LOOP_CASES", "").split(",") if x]
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    with tempfile.TemporaryDirectory(prefix="bench_loop_") as tmp:
        for i, case in enumerate(CASES):
            if only and str(i) not in only:
                continue
            work = Path(keep) / f"case{i}" if keep else Path(tmp) / f"case{i}"
            work.mkdir(parents=True, exist_ok=True)
            try:
                print_run(fly(case, work))
            except RuntimeError as exc:   # one broken case does not hide the others
                print(f"-- {case.label}\n   FAILED: {exc}\n", flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


# ------------------------------------------------------------------ instrumented daemon


def _classify(data: bytes) -> str:
    """'obs', 'digest' or 'other' for one MAVLink 2 frame (TUNNEL payload_type first)."""
    if len(data) >= 12 and data[0] == 0xFD:
        msgid = data[7] | data[8] << 8 | data[9] << 16
        if msgid == TUNNEL_ID:
            ptype = data[10] | data[11] << 8
            if ptype == PAYLOAD_OBSERVATION:
                return "obs"
            if ptype == PAYLOAD_DIGEST:
                return "digest"
    return "other"


def _daemon_main(out_path: Path, argv: list[str]) -> int:
    """`mavplan ARGV`, instrumented; writes {"swarm": ..., "latency_ms": ...} to out_path.

    swarm: per agent (swarm port), writes and bytes by kind. latency_ms: per UAV, per
    ReplanRecord, the time from the dirty flag's `dirty_since` as it was when the replan
    started to the end of the upload (ReplanRecord.latency_ms reads `dirty_since` at the
    end, after observations that arrived during the replan may have reset it).
    """
    from mavplan import cli
    from mavplan.daemon import replanner, swarm

    counts: dict[str, dict[str, int]] = {}
    latency: dict[str, list[float | None]] = {}
    original_write = swarm.SwarmTransport._write   # broadcasts and unicast resends
    original_replan = replanner.Replanner.replan

    def write(self: swarm.SwarmTransport, peers: list[tuple[str, int]], data: bytes) -> None:
        key = getattr(self, "_bench_key", None)
        if key is None:
            key = str(self.sock.getsockname()[1])
            self._bench_key = key  # type: ignore[attr-defined]
        c = counts.setdefault(key, {})
        kind = _classify(data)
        c[f"{kind}_packets"] = c.get(f"{kind}_packets", 0) + 1
        c[f"{kind}_bytes"] = c.get(f"{kind}_bytes", 0) + len(data)
        original_write(self, peers, data)

    def replan(self: replanner.Replanner, trigger: str, first: bool = False) -> bool:
        since = self.knowledge.dirty_since
        n = len(self.report.replans)
        ok = original_replan(self, trigger, first)
        if len(self.report.replans) > n:
            r = self.report.replans[-1]
            lat = latency.setdefault(str(self.spec.id), [])
            lat.extend([None] * (n - len(lat)))
            lat.append(None if since is None else
                       r.t_wall * 1e3 + r.plan_ms + r.upload_ms - since * 1e3)
        return ok

    faulthandler.register(signal.SIGUSR1, all_threads=True)
    swarm.SwarmTransport._write = write  # type: ignore[method-assign]
    replanner.Replanner.replan = replan  # type: ignore[method-assign]
    try:
        return cli.main(argv)
    finally:
        tmp = out_path.with_name(out_path.name + ".tmp")
        tmp.write_text(json.dumps({"swarm": counts, "latency_ms": latency}))
        os.replace(tmp, out_path)


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "daemon":
        raise SystemExit(_daemon_main(Path(sys.argv[2]), sys.argv[3:]))
    run()
