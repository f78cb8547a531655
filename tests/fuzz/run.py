"""Coverage-guided fuzzing of the targets in tests/fuzz/targets.py with atheris (libFuzzer).

    python -m tests.fuzz.run                     # every target, 60 s each
    python -m tests.fuzz.run --seconds 600 wpl_file plan_file
    python -m tests.fuzz.run --one wpl_file ...  # (internal) run one target in this process

Each target runs in its own process (libFuzzer exits the process when done), from a seed
corpus of valid inputs, with a fixed seed, a per-input timeout (a hang is a finding) and
an RSS limit (so is unbounded memory). A crashing input is written to --artifacts and the
run reports it; turn each finding into a regression test (tests/fuzz/test_regressions.py).
Prints, per target, the executions and the findings.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class FuzzResult:
    target: str
    executions: int
    findings: list[Path]
    returncode: int
    log: str


def _one(target: str, libfuzzer_args: list[str]) -> None:
    import atheris

    with atheris.instrument_imports(include=["mission_planner", "mavlink_bridge", "sitl"],
                                    exclude=["mavlink_bridge.dialect"]):
        from tests.fuzz import targets
    fn = targets.TARGETS[target]
    fn(b"")  # import everything the target needs (and instrument it) before fuzzing
    atheris.Setup([sys.argv[0], *libfuzzer_args], fn)
    atheris.Fuzz()


def fuzz(target: str, seconds: float, seed: int = 1, artifacts: Path | None = None,
         corpus: Path | None = None, rss_mb: int = 2048, timeout_s: int = 10) -> FuzzResult:
    """Run one target for `seconds` in a child process; executions and crash files."""
    from tests.fuzz import targets

    with tempfile.TemporaryDirectory(prefix=f"fuzz-{target}-") as tmp:
        work = Path(tmp)
        corpus_dir = corpus or (work / "corpus")
        corpus_dir.mkdir(parents=True, exist_ok=True)
        for i, data in enumerate(targets.SEEDS()[target]):
            (corpus_dir / f"seed-{i}").write_bytes(data)
        art = artifacts or (work / "artifacts")
        art.mkdir(parents=True, exist_ok=True)
        args = [f"-max_total_time={max(1, int(seconds))}", f"-seed={seed}",
                f"-rss_limit_mb={rss_mb}", f"-timeout={timeout_s}", "-print_final_stats=1",
                f"-artifact_prefix={art}/", "-max_len=4096", str(corpus_dir)]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        proc = subprocess.run([sys.executable, "-m", "tests.fuzz.run", "--one", target, "--",
                               *args], capture_output=True, text=True, env=env, cwd=REPO,
                              timeout=seconds + 300)
        log = proc.stdout + proc.stderr
        m = re.search(r"stat::number_of_executed_units:\s*(\d+)", log)
        executions = int(m.group(1)) if m else 0
        found = sorted(p for p in art.iterdir() if p.name.startswith(("crash-", "timeout-",
                                                                      "oom-", "leak-")))
        if artifacts is None and found:  # keep them: the temp dir goes away
            keep = REPO / ".fuzz-findings"
            keep.mkdir(exist_ok=True)
            found = [Path(keep / p.name) for p in found if (keep / p.name).write_bytes(
                p.read_bytes()) is not None]
        return FuzzResult(target, executions, found, proc.returncode, log)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--one"]:
        target, rest = argv[1], argv[2:]
        _one(target, rest[1:] if rest[:1] == ["--"] else rest)
        return 0
    from tests.fuzz import targets

    p = argparse.ArgumentParser(prog="python -m tests.fuzz.run", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("targets", nargs="*", metavar="TARGET",
                   help=f"targets to run (default all: {', '.join(targets.TARGETS)})")
    p.add_argument("--seconds", type=float, default=60.0, help="per target (default 60)")
    p.add_argument("--seed", type=int, default=1, help="libFuzzer seed (default 1)")
    args = p.parse_args(argv)
    if args.seconds <= 0:
        p.error(f"--seconds: must be > 0, got {args.seconds:g}")
    unknown = [t for t in args.targets if t not in targets.TARGETS]
    if unknown:
        p.error(f"unknown target(s): {', '.join(unknown)}")
    total_exec, total_found = 0, 0
    for name in args.targets or list(targets.TARGETS):
        print(f"fuzzing {name} for {args.seconds:g} s ...", file=sys.stderr, flush=True)
        r = fuzz(name, args.seconds, args.seed)
        total_exec += r.executions
        total_found += len(r.findings)
        status = "ok" if r.returncode == 0 and not r.findings else \
            f"FINDINGS (exit {r.returncode}): " + ", ".join(str(f) for f in r.findings)
        print(f"{name}: {r.executions} executions, {len(r.findings)} finding(s): {status}",
              flush=True)
        if r.returncode != 0 and not r.findings:
            print(r.log[-3000:], file=sys.stderr)
    print(f"total: {total_exec} executions, {total_found} finding(s)")
    return 1 if total_found else 0


if __name__ == "__main__":
    raise SystemExit(main())
