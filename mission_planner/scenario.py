"""Scenario files: the territory, the threat, the intel, the planner settings and the fleet.

A scenario is TOML (read with tomllib) and every field is checked here, so that the
rest of the code can trust its values. Errors name the file and the field
(`paper.toml: planner.w: must be within [0, 1], got 1.5`). docs/scenario.md documents
each field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mission_planner.errors import ScenarioError

if TYPE_CHECKING:
    from mission_planner.planner_change import PlannerChange

Cell = tuple[int, int]

BUNDLED_PACKAGE = "mission_planner.scenarios"
ENDINGS = ("land", "loiter", "rtl")
CRITERIA = ("risk", "distance")
COST_MODES = ("linear", "survival")
SEARCHES = ("sweep", "larac", "exact")  # bound-mode searches (docs/model.md)


@dataclass(frozen=True)
class Grid:
    """The territory: nx x ny square cells, georeferenced at the south-west corner."""

    nx: int
    ny: int
    cell_size_m: float
    origin_lat: float
    origin_lon: float
    heading_deg: float = 0.0

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    def contains(self, cell: Cell) -> bool:
        x, y = cell
        return 0 <= x < self.nx and 0 <= y < self.ny


@dataclass(frozen=True)
class Threat:
    """The hostile agents: how many (known a priori), how strong, and where (truth)."""

    n_hostile: int
    firing_strength: float = 0.5
    k_o: float = 1.0
    k_n1: float = 0.5
    k_n2: float = 0.25
    agents: tuple[Cell, ...] = ()
    agent_strengths: tuple[float, ...] = ()  # per agent, same order as agents


@dataclass(frozen=True)
class Intel:
    """Cells known before take-off."""

    occupied: tuple[Cell, ...] = ()
    empty: tuple[Cell, ...] = ()


@dataclass(frozen=True)
class PlannerConfig:
    """How paths are chosen: a fixed w, or a time bound with a sweep over w."""

    w: float | None = None
    bound: float | None = None
    w_step: float = 0.1
    criterion: str = "risk"
    psi: float | None = None  # None means "auto" (docs/model.md#edge-cost)
    cost: str = "linear"
    search: str = "larac"     # bound mode: sweep (the paper's), larac or exact

    @property
    def mode(self) -> str:
        return "bound" if self.bound is not None else "fixed"

    @property
    def fixed_w(self) -> float:
        return 1.0 if self.w is None else self.w


@dataclass(frozen=True)
class UavSpec:
    id: int
    start: Cell
    goal: Cell
    speed_mps: float


@dataclass(frozen=True)
class Fleet:
    altitude_m: float
    speed_mps: float
    uavs: tuple[UavSpec, ...]
    ending: str = "land"
    max_leg_m: float = 0.0  # 0 = no limit on a waypoint leg's length


@dataclass(frozen=True)
class GeofenceConfig:
    enabled: bool = True
    n1_ring: bool = False
    inclusion: bool = False
    action: str = "hold"  # what a breach triggers in the SITL: hold, rtl, land


@dataclass(frozen=True)
class SensorConfig:
    false_positive: float = 0.0
    false_negative: float = 0.0


@dataclass(frozen=True)
class CommsConfig:
    """The swarm link of the in-process simulation (docs/scenario.md, `[comms]`)."""

    range_m: float = math.inf
    relay: bool = False
    latency_s: float = 0.0
    loss: float = 0.0
    recovery: bool = False
    retry_s: float = 1.0


@dataclass(frozen=True)
class Scenario:
    name: str
    grid: Grid
    threat: Threat
    intel: Intel
    planner: PlannerConfig
    fleet: Fleet
    geofence: GeofenceConfig = field(default_factory=GeofenceConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    source: str = "<memory>"
    comms: CommsConfig | None = None  # None: perfect communication
    schedule: tuple[PlannerChange, ...] = ()  # [[planner.change]], in file order

    def uav(self, uav_id: int) -> UavSpec:
        for u in self.fleet.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(uav_id)


# --------------------------------------------------------------------------- validation

_SCHEMA: dict[str, set[str]] = {
    "": {"name", "grid", "threat", "intel", "planner", "fleet", "geofence", "sensor",
         "comms"},
    "grid": {"nx", "ny", "cell_size_m", "origin_lat", "origin_lon", "heading_deg"},
    "threat": {"n_hostile", "firing_strength", "k_o", "k_n1", "k_n2", "agents"},
    "intel": {"occupied", "empty"},
    "planner": {"w", "bound", "w_step", "criterion", "psi", "cost", "search", "change"},
    "planner.change": {"t_s", "uav", "w", "bound", "criterion", "psi", "w_step", "cost"},
    "fleet": {"altitude_m", "speed_mps", "uav", "ending", "max_leg_m"},
    "fleet.uav": {"id", "start", "goal", "speed_mps"},
    "geofence": {"enabled", "n1_ring", "inclusion", "action"},
    "sensor": {"false_positive", "false_negative"},
    "comms": {"range_m", "relay", "latency_s", "loss", "recovery", "retry_s"},
}


class _Reader:
    """Typed access to one TOML table, raising ScenarioError that names file and field."""

    def __init__(self, src: str, table: dict[str, Any], path: str,
                 allowed: set[str] | None = None) -> None:
        self.src = src
        self.table = table
        self.path = path
        if allowed is None:
            allowed = _SCHEMA.get(path.split("[")[0], set())
        for key in table:
            if key not in allowed:
                where = f"{path}.{key}" if path else key
                hint = ", ".join(sorted(allowed))
                raise ScenarioError(f"{src}: {where}: unknown field (known: {hint})")

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.src}: {self.where(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.table

    def sub(self, key: str, required: bool = True) -> _Reader:
        if key not in self.table:
            if required:
                raise self.fail(key, "missing table")
            return _Reader(self.src, {}, self.where(key))
        val = self.table[key]
        if not isinstance(val, dict):
            raise self.fail(key, "must be a table")
        return _Reader(self.src, val, self.where(key))

    def _get(self, key: str, default: Any) -> Any:
        if key not in self.table:
            if default is _REQUIRED:
                raise self.fail(key, "missing field")
            return default
        return self.table[key]

    def int_(self, key: str, default: Any = None, lo: int | None = None,
             hi: int | None = None) -> int:
        v = self._get(key, _REQUIRED if default is None else default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"must be an integer, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(key, f"must be >= {lo}, got {v}")
        if hi is not None and v > hi:
            raise self.fail(key, f"must be <= {hi}, got {v}")
        return v

    def float_(self, key: str, default: Any = None, lo: float | None = None,
               hi: float | None = None, lo_open: bool = False) -> float:
        v = self._get(key, _REQUIRED if default is None else default)
        return check_number(v, lambda m: self.fail(key, m), lo, hi, lo_open)

    def str_(self, key: str, default: Any = None, choices: tuple[str, ...] = ()) -> str:
        v = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string, got {v!r}")
        if choices and v not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def bool_(self, key: str, default: bool) -> bool:
        v = self._get(key, default)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false, got {v!r}")
        return v

    def cell(self, key: str, grid: Grid, value: Any = None, label: str | None = None) -> Cell:
        v = self._get(key, _REQUIRED) if value is None else value
        name = label or self.where(key)
        if (not isinstance(v, list) or len(v) != 2
                or any(isinstance(c, bool) or not isinstance(c, int) for c in v)):
            raise ScenarioError(f"{self.src}: {name}: must be a cell [x, y] of integers, got {v!r}")
        cell = (int(v[0]), int(v[1]))
        if not grid.contains(cell):
            raise ScenarioError(f"{self.src}: {name}: cell {list(cell)} is outside the "
                                f"{grid.nx} x {grid.ny} grid")
        return cell

    def cells(self, key: str, grid: Grid) -> tuple[Cell, ...]:
        v = self._get(key, [])
        if not isinstance(v, list):
            raise self.fail(key, "must be a list of cells [[x, y], ...]")
        return tuple(self.cell(key, grid, value=c, label=f"{self.where(key)}[{i}]")
                     for i, c in enumerate(v))


_REQUIRED = object()

# Field-by-field reading of other TOML documents (generator tables, experiment specs).
TableReader = _Reader


def check_number(v: Any, fail: Any, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise fail(f"must be a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise fail(f"must be finite, got {v!r}")
    if lo is not None and (f <= lo if lo_open else f < lo):
        raise fail(f"must be {'>' if lo_open else '>='} {lo:g}, got {f:g}")
    if hi is not None and f > hi:
        raise fail(f"must be <= {hi:g}, got {f:g}")
    return f


def parse_scenario(data: dict[str, Any], src: str) -> Scenario:
    """Validate a decoded TOML document; `src` names it in errors."""
    top = _Reader(src, data, "")
    name = top.str_("name", default=Path(src).stem)

    g = top.sub("grid")
    grid = Grid(
        nx=g.int_("nx", lo=1, hi=1 << 14),
        ny=g.int_("ny", lo=1, hi=1 << 14),
        cell_size_m=g.float_("cell_size_m", lo=0.0, lo_open=True, hi=1e5),
        origin_lat=g.float_("origin_lat", lo=-89.0, hi=89.0),
        origin_lon=g.float_("origin_lon", lo=-180.0, hi=180.0),
        heading_deg=g.float_("heading_deg", default=0.0, lo=-360.0, hi=360.0),
    )
    if grid.n_cells < 2:
        raise g.fail("nx", "the grid needs at least two cells")

    t = top.sub("threat")
    fs = t.float_("firing_strength", default=0.5, lo=0.0, hi=1.0)
    agents: list[Cell] = []
    strengths: list[float] = []
    raw_agents = t._get("agents", [])
    if not isinstance(raw_agents, list):
        raise t.fail("agents", "must be a list of cells [[x, y], ...] or [[x, y, fs], ...]")
    for i, a in enumerate(raw_agents):
        label = f"threat.agents[{i}]"
        if isinstance(a, list) and len(a) == 3:
            strengths.append(check_number(
                a[2], lambda m, lb=label: ScenarioError(f"{src}: {lb}: firing strength {m}"),
                0.0, 1.0))
            a = a[:2]
        else:
            strengths.append(fs)
        agents.append(t.cell("agents", grid, value=a, label=label))
    if len(set(agents)) != len(agents):
        raise t.fail("agents", "lists a cell twice")
    threat = Threat(
        n_hostile=t.int_("n_hostile", lo=0, hi=grid.n_cells),
        firing_strength=fs,
        k_o=t.float_("k_o", default=1.0, lo=0.0, hi=1.0),
        k_n1=t.float_("k_n1", default=0.5, lo=0.0, hi=1.0),
        k_n2=t.float_("k_n2", default=0.25, lo=0.0, hi=1.0),
        agents=tuple(agents),
        agent_strengths=tuple(strengths),
    )

    it = top.sub("intel", required=False)
    intel = Intel(occupied=it.cells("occupied", grid), empty=it.cells("empty", grid))
    both = set(intel.occupied) & set(intel.empty)
    if both:
        c = sorted(both)[0]
        raise it.fail("empty", f"cell {list(c)} is also listed in intel.occupied")

    p = top.sub("planner", required=False)
    psi: float | None = None
    if p.has("psi") and p.table["psi"] != "auto":
        psi = p.float_("psi", lo=0.0, lo_open=True)
    planner = PlannerConfig(
        w=p.float_("w", lo=0.0, hi=1.0) if p.has("w") else None,
        bound=p.float_("bound", lo=1.0) if p.has("bound") else None,
        w_step=p.float_("w_step", default=0.1, lo=0.0, lo_open=True, hi=1.0),
        criterion=p.str_("criterion", default="risk", choices=CRITERIA),
        psi=psi,
        cost=p.str_("cost", default="linear", choices=COST_MODES),
        search=p.str_("search", default="larac", choices=SEARCHES),
    )

    f = top.sub("fleet")
    speed = f.float_("speed_mps", lo=0.0, lo_open=True, hi=300.0)
    raw_uavs = f._get("uav", _REQUIRED)
    if not isinstance(raw_uavs, list) or not raw_uavs:
        raise f.fail("uav", "must hold at least one [[fleet.uav]] table")
    uavs: list[UavSpec] = []
    for i, raw in enumerate(raw_uavs):
        if not isinstance(raw, dict):
            raise f.fail("uav", f"entry {i} must be a table")
        u = _Reader(src, raw, f"fleet.uav[{i}]")
        uid = u.int_("id", lo=1, hi=250)
        start = u.cell("start", grid)
        goal = u.cell("goal", grid)
        if start == goal:
            raise u.fail("goal", f"equals start {list(start)}")
        uavs.append(UavSpec(id=uid, start=start, goal=goal,
                            speed_mps=u.float_("speed_mps", default=speed, lo=0.0,
                                               lo_open=True, hi=300.0)))
    ids = [u.id for u in uavs]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise f.fail("uav", f"id {dup} is used twice")
    fleet = Fleet(
        altitude_m=f.float_("altitude_m", lo=1.0, hi=10000.0),
        speed_mps=speed,
        uavs=tuple(uavs),
        ending=f.str_("ending", default="land", choices=ENDINGS),
        max_leg_m=f.float_("max_leg_m", default=0.0, lo=0.0),
    )

    gf = top.sub("geofence", required=False)
    geofence = GeofenceConfig(
        enabled=gf.bool_("enabled", True),
        n1_ring=gf.bool_("n1_ring", False),
        inclusion=gf.bool_("inclusion", False),
        action=gf.str_("action", default="hold", choices=("none", "hold", "rtl", "land")),
    )
    se = top.sub("sensor", required=False)
    sensor = SensorConfig(
        false_positive=se.float_("false_positive", default=0.0, lo=0.0, hi=1.0),
        false_negative=se.float_("false_negative", default=0.0, lo=0.0, hi=1.0),
    )
    comms = parse_comms(top.sub("comms")) if top.has("comms") else None
    schedule = parse_schedule(p, planner, fleet)
    return Scenario(name=name, grid=grid, threat=threat, intel=intel, planner=planner,
                    fleet=fleet, geofence=geofence, sensor=sensor, source=src, comms=comms,
                    schedule=schedule)


def parse_schedule(p: _Reader, planner: PlannerConfig, fleet: Fleet) -> tuple[PlannerChange, ...]:
    """`[[planner.change]]`: changes of the planner settings in flight
    (docs/model.md#planner-changes). Each must apply, in time order, to every UAV it reaches."""
    from mission_planner.planner_change import PlannerChange, PlannerChangeError
    from mission_planner.schedule import check_schedule

    raw = p._get("change", [])
    if not isinstance(raw, list):
        raise p.fail("change", "must hold [[planner.change]] tables")
    changes: list[PlannerChange] = []
    for i, entry in enumerate(raw):
        if not isinstance(entry, dict):
            raise p.fail("change", f"entry {i} must be a table")
        c = _Reader(p.src, entry, f"planner.change[{i}]")
        kw: dict[str, Any] = {"t_s": c.float_("t_s", lo=0.0, hi=1e9)}
        if c.has("uav"):
            kw["uav"] = c.int_("uav", lo=1, hi=250)
            if kw["uav"] not in {u.id for u in fleet.uavs}:
                raise c.fail("uav", f"no UAV {kw['uav']} in the fleet")
        for key in ("w", "bound", "w_step"):
            if c.has(key):
                kw[key] = c.float_(key)
        if c.has("psi"):
            kw["psi"] = 0.0 if c.table["psi"] == "auto" else c.float_("psi")
        for key, choices in (("criterion", CRITERIA), ("cost", COST_MODES)):
            if c.has(key):
                kw[key] = c.str_(key, choices=choices)
        try:
            changes.append(PlannerChange(**kw))
        except PlannerChangeError as exc:
            where = c.path if exc.field == "change" else c.where(exc.field)
            raise ScenarioError(f"{p.src}: {where}: {exc.reason}") from None
    check_schedule(changes, [u.id for u in fleet.uavs], planner, p.src)
    return tuple(changes)


def parse_comms(c: _Reader) -> CommsConfig:
    """`[comms]`: `range_m` is a number >= 0 or "inf" (the default)."""
    range_m = math.inf
    if c.has("range_m") and c.table["range_m"] != "inf":
        range_m = c.float_("range_m", lo=0.0)
    return CommsConfig(
        range_m=range_m,
        relay=c.bool_("relay", False),
        latency_s=c.float_("latency_s", default=0.0, lo=0.0, hi=1e6),
        loss=c.float_("loss", default=0.0, lo=0.0, hi=1.0),
        recovery=c.bool_("recovery", False),
        retry_s=c.float_("retry_s", default=1.0, lo=0.0, lo_open=True, hi=1e6),
    )


def bundled_names() -> list[str]:
    root = resources.files(BUNDLED_PACKAGE)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(ref: str | Path) -> Scenario:
    """Read a scenario (docs/scenario.md).

    Parameters
    ----------
    ref : str or Path
        A bundled name (`paper`, `small`, ...; `bundled_names()`) or a path to a TOML file.

    Returns
    -------
    Scenario
        The grid, threat, intel, planner settings and fleet, validated.

    Raises
    ------
    ScenarioError
        No such file or name, malformed TOML, or a field out of range (the message names
        the file and the field).
    """
    ref_s = str(ref)
    path = Path(ref_s)
    if path.suffix != ".toml" and ref_s in bundled_names():
        text = resources.files(BUNDLED_PACKAGE).joinpath(ref_s + ".toml").read_text("utf-8")
        src = f"{ref_s}.toml"
    else:
        if not path.exists():
            names = ", ".join(bundled_names())
            raise ScenarioError(f"{ref_s}: no such file, and not a bundled scenario ({names})")
        try:
            text = path.read_text("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{ref_s}: cannot read: {exc}") from None
        src = ref_s
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{src}: malformed TOML: {exc}") from None
    return parse_scenario(data, src)
