"""Mutation testing (`make mutate`): how many one-line changes of the product the tests catch.

Each module is mutated with mutmut in its own scratch copy of the repository (so the work
tree is never touched), and each mutant is run against that module's own test files only,
which keeps a run feasible on a small machine. Prints the score per module and writes the
surviving mutants' diffs and names beside the copies (the names can be tried again alone,
`--only-from`, after new tests are written). docs/testing.md records the results.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# module -> the tests each of its mutants runs (those that exist in the copy)
TESTS: dict[str, list[str]] = {
    # test_metrics.py checks the danger maps and beliefs against the plain reference model
    # without running a search (no numba compilation in the scratch copy)
    "mission_planner/habitat.py": ["tests/mission_planner/test_habitat.py",
                                   "tests/mission_planner/test_metrics.py"],
    # metrics.py: its own tests only (test_simulate.py flies the paper scenario at several
    # w, minutes per mutant on a loaded machine); they check it against the reference model
    "mission_planner/metrics.py": ["tests/mission_planner/test_metrics.py"],
    # simulate.py: the hand-computed and reference-model checks, and test_simulate.py's
    # tests on the small scenario; its paper-scenario fixture (three paper runs, minutes on
    # a loaded machine) would be paid again by every surviving mutant
    # (and test_simulate_ahead.py / _schedule.py / test_comms.py: the replans searched
    # ahead, the planner changes in flight, the runs with a [comms] link)
    # (test_simulate_mutants.py: _plan_pairs, the search ahead's worker, the lethal draw)
    "mission_planner/simulate.py": ["tests/mission_planner/test_model_reference.py",
                                    "tests/mission_planner/test_simulate_mutants.py",
                                    "tests/mission_planner/test_simulate_ahead.py",
                                    "tests/mission_planner/test_simulate_schedule.py",
                                    "tests/mission_planner/test_comms.py",
                                    *(f"tests/mission_planner/test_simulate.py::test_{t}" for t in (
                                        "bound_mode_whole_trip_fits",
                                        "same_seed_same_output_lethal",
                                        "small_scenario_deterministic",
                                        "block_centre_at_borders",
                                        "sensor_noise_reads_as_the_sitl_sensor",
                                        "a_run_reports_its_events_visits_and_progress",
                                        "a_run_that_does_not_end_is_stopped",
                                        "run_labels",
                                        "run_config_from_scenario_keeps_what_is_not_overridden",
                                        "run_config_from_scenario_takes_a_w_override",
                                        "a_uav_shot_down_stops_where_it_was_hit",
                                        "mission_planner_plans_with_every_setting_of_the_run"))],
    # the budget ellipse's pruning and the threads are sweep.py's; test_ellipse.py checks
    # that neither changes a result
    "mission_planner/sweep.py": ["tests/mission_planner/test_sweep.py",
                                 "tests/mission_planner/test_sweep_mutants.py",
                                 "tests/mission_planner/test_ellipse.py"],
    "mission_planner/plan_file.py": ["tests/mission_planner/test_plan_file.py",
                                     "tests/mission_planner/test_plan_file_mutants.py"],
    "mavlink_bridge/mission_client.py": ["tests/mavlink_bridge/test_mission_client.py",
                                         "tests/mavlink_bridge/test_mission_client_mutants.py"],
}
LISTED = ("habitat", "sweep", "simulate", "metrics", "mission_builder", "wpl_file",
          "plan_file", "mission_check")

# mutmut's exit codes per mutant
SURVIVED = {0}
NO_TESTS = {5, 33}
TIMEOUT = {24, -24, 36, 152, 255}


def module_path(name: str) -> str:
    if name.endswith(".py"):
        return name
    if name == "mission_client":
        return "mavlink_bridge/mission_client.py"
    return f"mission_planner/{name}.py"


def module_name(module: str) -> str:
    """The dotted name mutmut gives a module's mutants (`mission_planner.sweep.x_f__mutmut_1`)."""
    return module.removesuffix(".py").replace("/", ".")


def all_modules() -> list[str]:
    mods = sorted(str(p.relative_to(REPO)) for p in (REPO / "mission_planner").glob("*.py")
                  if p.name != "__init__.py")
    return [*mods, "mavlink_bridge/mission_client.py"]


def tests_for(module: str, root: Path) -> list[str]:
    stem = Path(module).stem
    pkg = Path(module).parts[0]
    default = [f"tests/{pkg}/test_{stem}.py"]
    chosen = TESTS.get(module, default)
    if module not in TESTS or not any(t.startswith(default[0] + "::") for t in chosen):
        chosen = chosen + default
    return [t for t in dict.fromkeys(chosen) if (root / t.split("::")[0]).exists()]


def make_copy(dest: Path, rev: str | None) -> None:
    """The repository's files (tracked and new, or those of `rev`) copied into dest."""
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    if rev is not None:
        with tempfile.TemporaryFile() as tmp:
            subprocess.run(["git", "archive", rev], cwd=REPO, stdout=tmp, check=True)
            tmp.seek(0)
            with tarfile.open(fileobj=tmp) as tar:
                tar.extractall(dest, filter="data")
        return
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO,
                           check=True, capture_output=True, text=True).stdout.split()
    for f in files:
        src = REPO / f
        if src.is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / f)


def reuse_numba_cache(dest: Path) -> None:
    """Copy numba's on-disk cache of unchanged sources, so a copy need not recompile."""
    for cached in REPO.glob("*/__pycache__/*.nb[ic]"):
        src = cached.parent.parent / (cached.name.split(".")[0] + ".py")
        mirror = dest / src.relative_to(REPO)
        if not (src.is_file() and mirror.is_file()
                and mirror.read_bytes() == src.read_bytes()):
            continue
        st = src.stat()
        os.utime(mirror, ns=(st.st_atime_ns, st.st_mtime_ns))  # the stamp numba checks
        (mirror.parent / "__pycache__").mkdir(exist_ok=True)
        shutil.copy2(cached, mirror.parent / "__pycache__" / cached.name)


def configure(root: Path, module: str, tests: list[str]) -> None:
    with (root / "pyproject.toml").open("a", encoding="utf-8") as fh:
        fh.write("\n[tool.mutmut]\n")
        fh.write(f"source_paths = [{json.dumps(module)}]\n")
        fh.write(f"pytest_add_cli_args_test_selection = {json.dumps(tests)}\n")
        fh.write('also_copy = ["mission_planner", "mavlink_bridge", "sitl", "mavplan", '
                 '"tests"]\n')
        # mutmut times each mutant out itself; numba's first compilation in a fresh copy
        # may take longer than the suite's per-test limit on a loaded machine
        fh.write('pytest_add_cli_args = ["--timeout=0", "-q"]\n')


def score(root: Path, module: str) -> dict[str, object]:
    meta = json.loads((root / "mutants" / f"{module}.meta").read_text("utf-8"))
    codes: dict[str, int | None] = meta["exit_code_by_key"]
    survived = sorted(k for k, c in codes.items() if c in SURVIVED)
    no_tests = sorted(k for k, c in codes.items() if c in NO_TESTS)
    unchecked = [k for k, c in codes.items() if c is None]
    timeout = [k for k, c in codes.items() if c in TIMEOUT]
    total = len(codes) - len(unchecked)
    killed = total - len(survived) - len(no_tests)
    return {"module": module, "total": total, "killed": killed, "timeout": len(timeout),
            "survived": survived, "no_tests": no_tests,
            "score": round(100.0 * killed / total, 1) if total else 100.0}


def run_module(module: str, work: Path, rev: str | None, mutmut: str,
               only: list[str] | None = None) -> dict[str, object]:
    root = work / Path(module).stem
    make_copy(root, rev)
    reuse_numba_cache(root)
    tests = tests_for(module, root)
    if not tests:
        raise SystemExit(f"mutate: no test file for {module}")
    configure(root, module, tests)
    print(f"mutate: {module} against {' '.join(tests)}", file=sys.stderr, flush=True)
    log = (root / "mutmut.log").open("w", encoding="utf-8")
    names = [n for n in only or [] if n.startswith(module_name(module) + ".")]
    if only is not None and not names:
        raise SystemExit(f"mutate: --only-from names no mutant of {module}")
    rc = subprocess.run([mutmut, "run", "--max-children", "1", *names], cwd=root, stdout=log,
                        stderr=subprocess.STDOUT, env={**os.environ, "PYTHONHASHSEED": "0"})
    log.close()
    if rc.returncode != 0:
        tail = (root / "mutmut.log").read_text("utf-8", "replace")[-2000:]
        raise SystemExit(f"mutate: mutmut failed on {module} (exit {rc.returncode}):\n{tail}")
    result = score(root, module)
    (root / "survivors.txt").write_text(
        "".join(f"{n}\n" for n in [*result["survived"], *result["no_tests"]]),  # type: ignore[misc]
        "utf-8")
    (root / "survivors.diff").write_text(
        mutant_diffs(root / "mutants" / module, [*result["survived"],  # type: ignore[misc]
                                                 *result["no_tests"]]), "utf-8")
    return result


def mutant_diffs(mutated: Path, names: list[str]) -> str:
    """Each mutant's changed lines against the original function, read from mutmut's
    mutated copy of the module (`mutmut show` takes seconds per mutant)."""
    src = mutated.read_text("utf-8")
    lines = src.splitlines()
    funcs = {node.name: lines[node.lineno - 1:node.end_lineno or node.lineno]
             for node in ast.walk(ast.parse(src))
             if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
             and "__mutmut_" in node.name}
    out = []
    for name in names:
        fn = name.rsplit(".", 1)[-1]
        orig = fn.rsplit("__mutmut_", 1)[0] + "__mutmut_orig"
        if fn not in funcs or orig not in funcs:
            out.append(f"# {name}: not found in {mutated.name}\n")
            continue
        a = [line.replace(orig, "f") for line in funcs[orig]]
        b = [line.replace(fn, "f") for line in funcs[fn]]
        changed = [d for d in difflib.unified_diff(a, b, lineterm="", n=0)
                   if d[:1] in "+-" and d[:3] not in ("+++", "---")]
        out.append(f"# {name}\n" + "\n".join(changed) + "\n")
    return "".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tools/mutate.py", description=__doc__)
    p.add_argument("modules", nargs="*",
                   help="module names or paths (default: all of mission_planner/ and "
                        "mavlink_bridge/mission_client.py); 'listed' for the eight of "
                        "docs/testing.md")
    p.add_argument("--work", type=Path, default=REPO / ".mutation",
                   help="scratch folder for the copies (default .mutation/)")
    p.add_argument("--rev", default=None,
                   help="mutate the files of this git revision instead of the work tree")
    p.add_argument("--json", type=Path, default=None, help="also write the scores here")
    p.add_argument("--only-from", type=Path, default=None, metavar="FILE",
                   help="try only the mutants named in FILE, one a line (e.g. an earlier "
                        "run's survivors.txt, copied out of --work first); the score is "
                        "then over those")
    args = p.parse_args(argv)
    only = None
    if args.only_from is not None:
        try:
            only = args.only_from.read_text("utf-8").split()
        except OSError as e:
            p.error(f"--only-from: {args.only_from}: {e.strerror}")
    names: list[str] = []
    for n in args.modules or all_modules():
        names += list(LISTED) if n == "listed" else [n]
    mutmut = shutil.which("mutmut", path=str(Path(sys.executable).parent)) or "mutmut"
    results = []
    for name in names:
        r = run_module(module_path(name), args.work, args.rev, mutmut, only)
        results.append(r)
        print(f"{r['module']}: {r['killed']}/{r['total']} killed ({r['score']}%), "
              f"{len(r['survived'])} survived, {len(r['no_tests'])} not covered",  # type: ignore[arg-type]
              flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n", "utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
