"""`mavplan demo`: the SITL and the replan daemon as separate processes, per configuration.

Each configuration flies the whole fleet over real UDP MAVLink on loopback; the flown
missions are then evaluated with the same bookkeeping as `mavplan simulate`
(mission_planner.metrics) and printed as the paper's Table 2.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from mavplan.daemon.comms_link import CLOCK_TOLERANCE_S
from mavplan.procs import free_port_blocks, stop_process
from mavplan.report import table2
from mission_planner.errors import InputError
from mission_planner.fleet_plan import plan_fleet
from mission_planner.habitat import Belief
from mission_planner.metrics import Flight, Heard, Visit, evaluate
from mission_planner.scenario import Scenario
from mission_planner.simulate import MissionPlanner, RunConfig, fleet_mean

MAX_PARALLEL_FLEET = 40  # a free port block (mavplan.procs) holds 40 vehicles
MAX_DOC_WORKERS = 4      # processes drawing documents and figures at once, at most


@dataclass
class DemoOptions:
    scenario_ref: str
    scenario: Scenario
    configs: list[RunConfig]
    out: Path
    lockstep: bool = True
    speedup: float = 20.0
    model: str = "ideal"
    base_port: int = 14580
    swarm_port: int = 15540
    lethal: bool = False
    seed: int = 0
    timeout: float = 300.0
    planner_flags: list[str] = field(default_factory=list)
    autopilot: str = "px4"          # the SITL's --autopilot LIST
    sensor: str = "vehicle"         # "emulated": the SITL sends no reports, the daemon emulates
    jobs: int | None = None         # configurations flown at once (None: all in lockstep)


def _tag(cfg: RunConfig) -> str:
    return cfg.label.replace(" ", "").replace("=", "")


def flights_from_report(report: dict[str, Any]) -> list[Flight]:
    out = []
    for u in report["uavs"]:
        visits = [Visit(float(v["t"]), (int(v["cell"][0]), int(v["cell"][1])),
                        tuple(((int(x), int(y)), bool(o)) for x, y, o in v["sensed"]))
                  for v in u["visits"]]
        out.append(Flight(int(u["id"]), visits, lost=bool(u["lost"]),
                          replans=len(u["replans"])))
    return out


def heard_from_report(report: dict[str, Any]) -> dict[int, list[Heard]] | None:
    """What each UAV heard over a `[comms]` link (None: the link was perfect)."""
    if not any("heard" in u for u in report["uavs"]):
        return None
    return {int(u["id"]): [Heard(float(h["t"]), float(h["sent"]), int(h["from"]),
                                 tuple(((int(x), int(y)), bool(o)) for x, y, o in h["sensed"]))
                           for h in u.get("heard", [])]
            for u in report["uavs"]}


def latency_summary(report: dict[str, Any]) -> dict[str, float]:
    lat = [r["latency_ms"] for u in report["uavs"] for r in u["replans"] if r["uploaded"]]
    plan = [r["plan_ms"] for u in report["uavs"] for r in u["replans"]]
    out: dict[str, float] = {"replans": float(sum(len(u["replans"]) for u in report["uavs"])),
                             "uploads": float(len(lat))}
    if lat:
        out.update(p50=float(np.percentile(lat, 50)), p95=float(np.percentile(lat, 95)),
                   max=float(np.max(lat)))
    if plan:
        out["plan_p50"] = float(np.percentile(plan, 50))
    return out


def message_summary(report: dict[str, Any]) -> dict[str, float]:
    sent = sum(u["swarm"]["sent_packets"] for u in report["uavs"])
    sent_bytes = sum(u["swarm"]["sent_bytes"] for u in report["uavs"])
    n_obs = max((u["observations_held"] for u in report["uavs"]), default=0)
    peers = max(len(report["uavs"]) - 1, 1)
    return {"swarm_messages_sent": float(sent), "swarm_bytes_sent": float(sent_bytes),
            "observations": float(n_obs),
            "messages_per_observation": sent / n_obs if n_obs else 0.0,
            "datagrams_per_observation": sent * peers / n_obs if n_obs else 0.0,
            "bytes_per_observation": sent_bytes * peers / n_obs if n_obs else 0.0}


class _Progress:
    def __init__(self, label: str, stream: IO[str]) -> None:
        self.label = label
        self.stream = stream
        self.tty = stream.isatty()
        self.last = ""

    def line(self, text: str) -> None:
        self.last = text
        if self.tty:
            self.stream.write(f"\r{self.label}: {text[:100]:<100}")
            self.stream.flush()

    def done(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + " " * 110 + "\r")
        self.stream.write(f"{self.label}: {text}\n")
        self.stream.flush()


def demo_jobs(opts: DemoOptions) -> int:
    """How many configurations fly at once: all of them in lockstep, where the flights do
    not depend on timing (each waits for its own daemon), one in real time."""
    if opts.jobs is not None:
        return max(1, min(opts.jobs, len(opts.configs)))
    if not opts.lockstep or len(opts.scenario.fleet.uavs) > MAX_PARALLEL_FLEET:
        return 1
    return max(1, len(opts.configs))


def port_blocks(opts: DemoOptions, jobs: int) -> list[tuple[int, int]]:
    """(base port, swarm port) per configuration: the options' for the first, free blocks
    on 127.0.0.1 for the others when several fly at once."""
    n = len(opts.scenario.fleet.uavs)

    def ports(block: tuple[int, int]) -> set[int]:
        b, s = block
        return {b + i for i in range(n)} | {b - 40 + i for i in range(n)} | {s + i
                                                                          for i in range(n)}

    blocks = [(opts.base_port, opts.swarm_port)]
    taken = ports(blocks[0])
    for _ in opts.configs[1:]:
        block = blocks[0]
        if jobs > 1:
            for _try in range(100):
                block = free_port_blocks(n)
                if not ports(block) & taken:
                    break
            else:
                raise InputError("no free block of UDP ports on 127.0.0.1 for the "
                                 "configurations flown at once (try --jobs 1)")
            taken |= ports(block)
        blocks.append(block)
    return blocks


def fly_once(opts: DemoOptions, cfg: RunConfig, work: Path, stream: IO[str],
             ports: tuple[int, int] | None = None,
             abort: threading.Event | None = None) -> dict[str, Any]:
    """One configuration: start both processes, wait for the daemon, stop the SITL
    (early, with an error, once `abort` is set)."""
    py = [sys.executable, "-m", "mavplan"]
    tag = _tag(cfg)
    base_port, swarm_port = ports or (opts.base_port, opts.swarm_port)
    logs = opts.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    sitl_cmd = py + ["sitl", opts.scenario_ref, "--model", opts.model, "--base-port",
                     str(base_port), "--seed", str(opts.seed), "--status-every", "5"]
    sitl_cmd += ["--lockstep"] if opts.lockstep else ["--speedup", str(opts.speedup)]
    if opts.lethal:
        sitl_cmd.append("--lethal")
    sitl_cmd += ["--autopilot", opts.autopilot]
    if opts.sensor == "emulated":
        sitl_cmd.append("--no-sensor")
    report_path = work / f"{tag}.json"
    daemon_cmd = py + ["replan", opts.scenario_ref, "--connect-base",
                       str(base_port - 40), "--swarm-port", str(swarm_port),
                       "--exit-when-done", "--report", str(report_path), "--status-every",
                       "0.5", "--missions-dir", str(opts.out / "missions" / tag),
                       "--tlog-dir", str(opts.out / "tlogs" / tag)]
    p = cfg.planner
    daemon_cmd += ["--w", str(p.w)] if p.w is not None else ["--bound", str(p.bound)]
    daemon_cmd += opts.planner_flags
    daemon_cmd += ["--autopilot", opts.autopilot if "," not in opts.autopilot else "auto",
                   "--sensor", opts.sensor, "--seed", str(opts.seed)]
    if opts.lockstep:
        daemon_cmd.append("--lockstep")
    progress = _Progress(cfg.label, stream)
    t0 = time.monotonic()
    with open(logs / f"sitl_{tag}.log", "w") as sitl_log, \
            open(logs / f"replan_{tag}.log", "w") as daemon_log:
        sitl_log.write(f"mavplan demo: --base-port {base_port} --swarm-port {swarm_port}\n")
        sitl_log.flush()
        sitl = subprocess.Popen(sitl_cmd, stdout=sitl_log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        daemon = subprocess.Popen(daemon_cmd, stdout=subprocess.PIPE, stderr=daemon_log,
                                  stdin=subprocess.DEVNULL, text=True)
        try:
            assert daemon.stdout is not None

            def pump() -> None:
                assert daemon.stdout is not None
                for line in daemon.stdout:
                    progress.line(line.strip())

            reader = threading.Thread(target=pump, daemon=True)
            reader.start()
            deadline = time.monotonic() + opts.timeout
            while daemon.poll() is None:
                if abort is not None and abort.is_set():  # another configuration failed
                    raise InputError(f"{cfg.label}: stopped")
                if time.monotonic() > deadline:
                    raise InputError(f"{cfg.label}: not finished within --timeout "
                                     f"{opts.timeout:g} s (logs in {logs})")
                (abort or threading.Event()).wait(0.2)
            reader.join(timeout=2.0)
            if sitl.poll() is not None:
                raise InputError(f"{cfg.label}: the SITL exited early (code {sitl.returncode}); "
                                 f"see {logs / f'sitl_{tag}.log'}")
        finally:
            stop_process(daemon)
            stop_process(sitl)
    if daemon.returncode not in (0, None) or not report_path.exists():
        raise InputError(f"{cfg.label}: the replan daemon failed (code {daemon.returncode}); "
                         f"see {logs / f'replan_{tag}.log'}")
    report: dict[str, Any] = json.loads(report_path.read_text("utf-8"))
    progress.done(f"{progress.last} ({time.monotonic() - t0:.1f} s)")
    return report


def run_doc(opts: DemoOptions, cfg: RunConfig, report: dict[str, Any]) -> dict[str, Any]:
    sc = opts.scenario
    results = evaluate(sc, flights_from_report(report),
                       use_model_times=opts.lockstep and opts.model == "ideal",
                       heard=heard_from_report(report), heard_tolerance_s=CLOCK_TOLERANCE_S)
    mp = MissionPlanner(sc, cfg)
    p = cfg.planner
    doc: dict[str, Any] = {
        "w": p.w, "bound": p.bound, "psi": mp.psi, "criterion": p.criterion,
        "cost": p.cost, "lethal": opts.lethal, "seed": opts.seed,
        "uavs": [u.to_json() for u in results]}
    doc["changes"] = sorted((c for u in report["uavs"] for c in u.get("schedule", [])),
                            key=lambda c: (c["applied_s"], c["uav"]))
    mean = fleet_mean(results)
    doc["mean"] = mean
    doc["replan_latency_ms"] = latency_summary(report)
    doc["messages"] = message_summary(report)
    doc["per_uav"] = [{"id": u["id"], "autopilot": u.get("autopilot", ""),
                       "sensor": u.get("sensor", ""), "uploads": u["uploads"],
                       "upload_failures": u["upload_failures"],
                       "replan_latency_ms": [r["latency_ms"] for r in u["replans"]],
                       "swarm": u["swarm"], "receiver": u["receiver"]}
                      for u in report["uavs"]]
    beliefs = {json.dumps(sorted(u["belief"])) for u in report["uavs"] if not u["lost"]}
    doc["beliefs_identical"] = len(beliefs) <= 1
    doc["wall_s"] = report.get("wall_s")
    return doc


def _figures(opts: DemoOptions, cfg: RunConfig, doc: dict[str, Any],
             report: dict[str, Any]) -> None:
    from mavplan.figures import changes_title, draw_paths

    sc = opts.scenario
    tag = _tag(cfg)
    paths = {u["id"]: [tuple(c) for c in u["path"]] for u in doc["uavs"]}
    then = changes_title((c["t_s"], c["effect"]) for c in doc.get("changes", []))
    draw_paths(sc, paths, f"{sc.name}: flown over MAVLink, {cfg.label}{then}",
               opts.out / f"{sc.name}_{tag}_flown.png",
               marks=[((c["cell"][0], c["cell"][1]), f"change: {c['effect']}")
                      for c in doc.get("changes", [])])
    final = Belief.from_scenario(sc)
    final.observe([((c[0], c[1]), bool(c[2])) for u in report["uavs"] for c in u["belief"]])
    hind = plan_fleet(sc, cfg, final).paths
    draw_paths(sc, hind, f"{sc.name}: paths with final knowledge at take-off, {cfg.label}",
               opts.out / f"{sc.name}_{tag}_hindsight.png")


def document(opts: DemoOptions, cfg: RunConfig, report: dict[str, Any]) -> dict[str, Any]:
    """One flown configuration's document, with its figures written (a worker's job)."""
    doc = run_doc(opts, cfg, report)
    _figures(opts, cfg, doc, report)
    return doc


def _documents_pool(n: int) -> ProcessPoolExecutor | None:
    """Worker processes for the documents and figures (about a second of CPU each, all
    due as the flights end: several cores draw at once); None for a single one, drawn
    here."""
    workers = min(n, os.cpu_count() or 1, MAX_DOC_WORKERS)
    if workers < 2:
        return None
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))


def run_demo(opts: DemoOptions, json_out: bool = False, stream: IO[str] = sys.stdout) -> int:
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    for sub in ("missions", "tlogs"):
        if (out / sub).exists():
            shutil.rmtree(out / sub)
    runs = []
    mode = "lockstep" if opts.lockstep else f"real time x{opts.speedup:g}"
    info = sys.stderr if json_out else stream
    print(f"demo {opts.scenario.name}: {len(opts.scenario.fleet.uavs)} UAVs, SITL "
          f"({opts.model}, {mode}) + replan daemon over UDP on 127.0.0.1", file=info)
    t0 = time.monotonic()
    jobs = demo_jobs(opts)
    blocks = port_blocks(opts, jobs)
    docs_pool = _documents_pool(len(opts.configs)) if jobs > 1 else None
    with tempfile.TemporaryDirectory(prefix="mavplan-demo-") as tmp, \
            ThreadPoolExecutor(max_workers=jobs) as pool:
        # the flights run in child processes (threads here only wait for them); each
        # document and its figures are made as its flight ends, in worker processes when
        # several flights end together (pyplot: one thread per process), and listed in
        # configuration order
        abort = threading.Event()
        flights = {pool.submit(fly_once, opts, cfg, Path(tmp), info, ports, abort): k
                   for k, (cfg, ports) in enumerate(zip(opts.configs, blocks, strict=True))}
        docs: dict[int, Future[dict[str, Any]] | dict[str, Any]] = {}
        try:
            for flight in as_completed(flights):
                k = flights[flight]
                report = flight.result()
                cfg = opts.configs[k]
                docs[k] = (docs_pool.submit(document, opts, cfg, report)
                           if docs_pool is not None else document(opts, cfg, report))
            for k in range(len(opts.configs)):
                d = docs[k]
                runs.append(d.result() if isinstance(d, Future) else d)
        except BaseException:
            abort.set()  # the other flights stop their processes and end
            for f in flights:
                f.cancel()
            raise
        finally:
            if docs_pool is not None:
                docs_pool.shutdown(cancel_futures=True)
    full = {"scenario": opts.scenario.name, "lockstep": opts.lockstep, "model": opts.model,
            "autopilot": opts.autopilot, "sensor": opts.sensor,
            "wall_s": time.monotonic() - t0, "runs": runs}
    tmp_report = out / ".report.json.tmp"
    tmp_report.write_text(json.dumps(full, indent=1) + "\n", "utf-8")
    os.replace(tmp_report, out / "report.json")
    if json_out:
        json.dump(full, stream, indent=1)
        stream.write("\n")
        return 0
    print(table2(runs, len(opts.scenario.fleet.uavs)), file=stream)
    lat = [r["replan_latency_ms"] for r in runs]
    for cfg, r, m in zip(opts.configs, lat, runs, strict=True):
        if "p50" in r:
            print(f"{cfg.label}: replan latency p50 {r['p50']:.1f} ms, p95 {r['p95']:.1f} ms, "
                  f"max {r['max']:.1f} ms over {int(r['uploads'])} uploads; "
                  f"{m['messages']['datagrams_per_observation']:.1f} datagrams per "
                  "observation", file=stream)
    print(f"wrote {out}/ (report.json, figures, missions/, tlogs/) in "
          f"{time.monotonic() - t0:.1f} s", file=stream)
    return 0
