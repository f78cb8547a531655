"""Experiment specs: which scenarios, which factors to cross, how many seeds.

A spec is TOML (docs/experiments.md). It is read field by field, like a scenario: an
error names the file and the field (`my.toml: factors.wind: unknown factor (known:
...)`), and is raised before anything is written.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from mission_planner.errors import InputError, ScenarioError
from mission_planner.generator import GeneratorSpec, parse_generator
from mission_planner.scenario import (
    COST_MODES,
    CRITERIA,
    Scenario,
    TableReader,
    check_number,
    load_scenario,
    parse_scenario,
)

__all__ = ["FACTORS", "ExperimentSpec", "ScenarioSource", "bundled_specs", "load_spec",
           "read_toml"]

SPECS_PACKAGE = "mavplan.experiments.specs"

# factor -> (kind, meaning); docs/experiments.md lists the same
FACTORS: dict[str, tuple[str, str]] = {
    "w": ("unit", "fixed weight of eq. 5 (one planner mode per level)"),
    "bound": ("bound", "time bound B, w sweep (one planner mode per level)"),
    "w_step": ("step", "sweep step"),
    "criterion": ("criterion", "risk or distance"),
    "cost": ("cost", "linear or survival"),
    "lethal": ("bool", "UAVs can be shot down"),
    "comm_range_m": ("range", "link range in metres (number >= 0 or \"inf\")"),
    "comm_relay": ("bool", "multi-hop relay through UAVs in range"),
    "comm_latency_s": ("nonneg", "link latency per hop, seconds"),
    "comm_loss": ("prob", "probability that a hop loses a message"),
    "comm_recovery": ("bool", "resend lost messages until they get through"),
    "sensor_false_positive": ("prob", "probability that an empty cell is sensed occupied"),
    "sensor_false_negative": ("prob", "probability that an occupied cell is sensed empty"),
}
TOP_FIELDS = {"name", "description", "seeds", "scenario", "generator", "factors"}


@dataclass(frozen=True)
class ScenarioSource:
    """One scenario entry: a fixed scenario (TOML text) or a generator (seeded)."""

    label: str
    toml_text: str | None = None   # a bundled or file scenario, as read
    generator: GeneratorSpec | None = None

    def build(self, seed: int) -> Scenario:
        if self.generator is not None:
            from mission_planner.generator import generate

            return generate(self.generator, seed)
        assert self.toml_text is not None
        return parse_scenario(tomllib.loads(self.toml_text), f"{self.label}.toml")

    def identity(self) -> str:
        """What the task id hashes: the scenario's content, not where it was found."""
        if self.generator is not None:
            return "generator:" + repr(sorted(self.generator.__dict__.items()))
        assert self.toml_text is not None
        return "toml:" + hashlib.sha256(self.toml_text.encode()).hexdigest()


@dataclass(frozen=True)
class ExperimentSpec:
    name: str
    description: str
    seeds: tuple[int, ...]
    sources: tuple[ScenarioSource, ...]
    factors: tuple[tuple[str, tuple[Any, ...]], ...]  # in FACTORS order
    path: str


def bundled_specs() -> list[str]:
    root = resources.files(SPECS_PACKAGE)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def read_toml(ref: str) -> tuple[dict[str, Any], str, Path | None]:
    """A bundled spec name or a file: (document, name for errors, folder of the file)."""
    path = Path(ref)
    if path.suffix != ".toml" and ref in bundled_specs():
        text = resources.files(SPECS_PACKAGE).joinpath(ref + ".toml").read_text("utf-8")
        src, base = f"{ref}.toml", None
    else:
        if not path.is_file():
            raise InputError(f"{ref}: no such file, and not a bundled spec "
                             f"({', '.join(bundled_specs())})")
        try:
            text = path.read_text("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{ref}: cannot read: {exc}") from None
        src, base = ref, path.parent
    try:
        return tomllib.loads(text), src, base
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{src}: malformed TOML: {exc}") from None


def load_spec(ref: str) -> ExperimentSpec:
    """Read and check a spec (bundled name or path).

    Raises
    ------
    InputError
        naming the file and field of the first problem found.
    """
    data, src, base = read_toml(ref)
    top = TableReader(src, data, "", allowed=TOP_FIELDS)
    name = top.str_("name", default=Path(src).stem)
    description = top.str_("description", default="")
    seeds = _seeds(top)
    sources = _scenarios(top, src, base) + _generators(top, src)
    if not sources:
        raise top.fail("scenario", "the spec names no [[scenario]] and no [[generator]]")
    labels = [s.label for s in sources]
    dup = next((lb for lb in labels if labels.count(lb) > 1), None)
    if dup is not None:
        raise top.fail("scenario", f"two entries are both named {dup!r}")
    return ExperimentSpec(name=name, description=description, seeds=seeds,
                          sources=tuple(sources), factors=_factors(top, src), path=src)


def _seeds(top: TableReader) -> tuple[int, ...]:
    v = top.table.get("seeds", 1)
    if isinstance(v, int) and not isinstance(v, bool):
        if not 1 <= v <= 1_000_000:
            raise top.fail("seeds", f"must be a count in [1, 1000000] or a list, got {v}")
        return tuple(range(v))
    if (isinstance(v, list) and v and all(isinstance(s, int) and not isinstance(s, bool)
                                          and s >= 0 for s in v)):
        if len(set(v)) != len(v):
            raise top.fail("seeds", "lists a seed twice")
        return tuple(v)
    raise top.fail("seeds", f"must be a count >= 1 or a non-empty list of integers >= 0, "
                            f"got {v!r}")


def _entries(top: TableReader, key: str) -> list[tuple[int, dict[str, Any]]]:
    raw = top.table.get(key, [])
    if isinstance(raw, dict):  # a single [generator] / [scenario] table
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise top.fail(key, f"must be [[{key}]] tables")
    return list(enumerate(raw))


def _scenarios(top: TableReader, src: str, base: Path | None) -> list[ScenarioSource]:
    out = []
    for i, entry in _entries(top, "scenario"):
        r = TableReader(src, entry, f"scenario[{i}]", allowed={"ref", "name"})
        ref = r.str_("ref")
        target = ref
        if ref.endswith(".toml") and base is not None and not Path(ref).is_absolute():
            target = str(base / ref)
        try:
            sc = load_scenario(target)
        except ScenarioError as exc:
            raise r.fail("ref", str(exc)) from None
        text = Path(target).read_text("utf-8") if Path(target).is_file() else (
            resources.files("mission_planner.scenarios").joinpath(ref + ".toml")
            .read_text("utf-8"))
        out.append(ScenarioSource(label=r.str_("name", default=sc.name), toml_text=text))
    return out


def _generators(top: TableReader, src: str) -> list[ScenarioSource]:
    out = []
    for i, entry in _entries(top, "generator"):
        try:
            g = parse_generator(entry, src, f"generator[{i}]")
        except ScenarioError as exc:
            raise InputError(str(exc)) from None
        out.append(ScenarioSource(label=g.name, generator=g))
    return out


def _factors(top: TableReader, src: str) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    raw = top.table.get("factors", {})
    if not isinstance(raw, dict):
        raise top.fail("factors", "must be a table")
    for key in raw:
        if key not in FACTORS:
            raise InputError(f"{src}: factors.{key}: unknown factor (known: "
                             f"{', '.join(FACTORS)})")
    out = []
    for key in FACTORS:
        if key not in raw:
            continue
        levels = raw[key]
        where = f"{src}: factors.{key}"
        if not isinstance(levels, list):
            levels = [levels]
        if not levels:
            raise InputError(f"{where}: empty level list (give at least one level)")
        checked = tuple(_level(FACTORS[key][0], v, f"{where}[{j}]") for j, v in enumerate(levels))
        if len(set(checked)) != len(checked):
            raise InputError(f"{where}: lists a level twice")
        out.append((key, checked))
    return tuple(out)


def _level(kind: str, v: Any, where: str) -> Any:
    def fail(msg: str) -> InputError:
        return InputError(f"{where}: {msg}")

    if kind == "bool":
        if not isinstance(v, bool):
            raise fail(f"must be true or false, got {v!r}")
        return v
    if kind in ("criterion", "cost"):
        choices = CRITERIA if kind == "criterion" else COST_MODES
        if v not in choices:
            raise fail(f"must be one of {', '.join(choices)}, got {v!r}")
        return v
    if kind == "range" and v == "inf":
        return math.inf
    lo, hi, lo_open = {"unit": (0.0, 1.0, False), "bound": (1.0, None, False),
                       "step": (0.0, 1.0, True), "range": (0.0, None, False),
                       "nonneg": (0.0, 1e6, False), "prob": (0.0, 1.0, False)}[kind]
    return check_number(v, fail, lo, hi, lo_open)
