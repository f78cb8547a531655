"""Random habitats: scenarios drawn from a `[generator]` table and a seed.

"100 random habitats like the paper's" is one generator and seeds 0-99: the same table
and seed always give the same scenario (docs/experiments.md describes the fields).
Layouts of the hostile agents: `uniform` over the grid, `clustered` around k random
centres, or `rows`: straight north-south rows, each centred on a point of a UAV's
straight route, as the bundled `paper` scenario has them. Fleet layouts: `converge`
(UAVs on the western edge, one target in the east, as `paper`), `parallel` (western
edge to eastern edge, each its own target) and `random` (starts in the western quarter,
targets in the eastern quarter).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mission_planner.errors import ScenarioError
from mission_planner.scenario import (
    Cell,
    Fleet,
    Grid,
    Intel,
    PlannerConfig,
    Scenario,
    TableReader,
    Threat,
    UavSpec,
)

__all__ = ["GENERATOR_FIELDS", "GeneratorSpec", "generate", "parse_generator"]

LAYOUTS = ("uniform", "clustered", "rows")
FLEET_LAYOUTS = ("converge", "parallel", "random")
GENERATOR_FIELDS = {
    "name", "nx", "ny", "cell_size_m", "origin_lat", "origin_lon", "n_hostile",
    "firing_strength", "layout", "clusters", "cluster_spread", "rows", "intel_fraction",
    "fleet", "n_uavs", "speed_mps", "altitude_m",
}


@dataclass(frozen=True)
class GeneratorSpec:
    """What a random habitat looks like; defaults are those of the bundled `paper`."""

    name: str = "generated"
    nx: int = 40
    ny: int = 30
    cell_size_m: float = 50.0
    origin_lat: float = 47.397742
    origin_lon: float = 8.545594
    n_hostile: int = 27
    firing_strength: float = 0.5
    layout: str = "rows"
    clusters: int = 3
    cluster_spread: float = 2.0  # cells, standard deviation around a cluster centre
    rows: int = 3
    intel_fraction: float = 0.0  # share of the agents known (intel.occupied) at take-off
    fleet: str = "converge"
    n_uavs: int = 10
    speed_mps: float = 15.0
    altitude_m: float = 60.0


def parse_generator(table: dict[str, Any], src: str, where: str = "generator") -> GeneratorSpec:
    """Validate one generator table; errors name `src` and the field.

    Raises
    ------
    ScenarioError
        on an unknown field or a bad value.
    """
    r = TableReader(src, table, where, allowed=GENERATOR_FIELDS)
    d = GeneratorSpec()
    spec = GeneratorSpec(
        name=r.str_("name", default=d.name),
        nx=r.int_("nx", default=d.nx, lo=3, hi=4096),
        ny=r.int_("ny", default=d.ny, lo=3, hi=4096),
        cell_size_m=r.float_("cell_size_m", default=d.cell_size_m, lo=0.0, lo_open=True,
                             hi=1e5),
        origin_lat=r.float_("origin_lat", default=d.origin_lat, lo=-89.0, hi=89.0),
        origin_lon=r.float_("origin_lon", default=d.origin_lon, lo=-180.0, hi=180.0),
        n_hostile=r.int_("n_hostile", default=d.n_hostile, lo=0),
        firing_strength=r.float_("firing_strength", default=d.firing_strength, lo=0.0, hi=1.0),
        layout=r.str_("layout", default=d.layout, choices=LAYOUTS),
        clusters=r.int_("clusters", default=d.clusters, lo=1, hi=1000),
        cluster_spread=r.float_("cluster_spread", default=d.cluster_spread, lo=0.0, hi=1e4),
        rows=r.int_("rows", default=d.rows, lo=1, hi=1000),
        intel_fraction=r.float_("intel_fraction", default=d.intel_fraction, lo=0.0, hi=1.0),
        fleet=r.str_("fleet", default=d.fleet, choices=FLEET_LAYOUTS),
        n_uavs=r.int_("n_uavs", default=d.n_uavs, lo=1, hi=250),
        speed_mps=r.float_("speed_mps", default=d.speed_mps, lo=0.0, lo_open=True, hi=300.0),
        altitude_m=r.float_("altitude_m", default=d.altitude_m, lo=1.0, hi=10000.0),
    )
    if spec.n_uavs > spec.ny:
        raise r.fail("n_uavs", f"must be <= ny ({spec.ny}): one start cell per row")
    free = spec.nx * spec.ny - 2 * spec.n_uavs
    if spec.n_hostile > free:
        raise r.fail("n_hostile", f"must be <= {free} (cells left after starts and goals)")
    return spec


def generate(spec: GeneratorSpec, seed: int) -> Scenario:
    """One random scenario.

    Parameters
    ----------
    spec : the generator's settings
    seed : which habitat (any integer >= 0)

    Returns
    -------
    Scenario
        named `<spec.name>-<seed>`; the starts are known empty (intel), as in `paper`.

    Raises
    ------
    ScenarioError
        if the seed is negative.
    """
    if seed < 0:
        raise ScenarioError(f"seed: must be >= 0, got {seed}")
    rng = np.random.default_rng([seed, spec.nx, spec.ny, spec.n_hostile])
    grid = Grid(nx=spec.nx, ny=spec.ny, cell_size_m=spec.cell_size_m,
                origin_lat=spec.origin_lat, origin_lon=spec.origin_lon)
    uavs = _fleet(spec, rng)
    reserved = {u.start for u in uavs} | {u.goal for u in uavs}
    agents = _agents(spec, rng, uavs, reserved)
    n_known = int(round(spec.intel_fraction * len(agents)))
    known = sorted(agents[i] for i in rng.choice(len(agents), size=n_known, replace=False)) \
        if n_known else []
    threat = Threat(n_hostile=len(agents), firing_strength=spec.firing_strength,
                    agents=tuple(agents),
                    agent_strengths=tuple(spec.firing_strength for _ in agents))
    intel = Intel(occupied=tuple(known), empty=tuple(sorted({u.start for u in uavs})))
    fleet = Fleet(altitude_m=spec.altitude_m, speed_mps=spec.speed_mps, uavs=tuple(uavs))
    return Scenario(name=f"{spec.name}-{seed}", grid=grid, threat=threat, intel=intel,
                    planner=PlannerConfig(), fleet=fleet, source=f"{spec.name}-{seed}")


def _fleet(spec: GeneratorSpec, rng: np.random.Generator) -> list[UavSpec]:
    nx, ny, n = spec.nx, spec.ny, spec.n_uavs
    ys = sorted(int(y) for y in rng.choice(ny, size=n, replace=False))
    if spec.fleet == "converge":
        lo, hi = ny // 4, max(ny // 4 + 1, (3 * ny) // 4)
        goal = (nx - 2, int(rng.integers(lo, hi)))
        pairs = [((0, y), goal) for y in ys]
    elif spec.fleet == "parallel":
        goals = [int(y) for y in rng.permutation(ys)]
        pairs = [((0, y), (nx - 1, g)) for y, g in zip(ys, goals, strict=True)]
    else:
        quarter = max(1, nx // 4)
        xs = rng.integers(0, quarter, size=n)
        gx = rng.integers(nx - quarter, nx, size=n)
        gy = rng.integers(0, ny, size=n)
        pairs = [((int(x), y), (int(a), int(b))) for x, y, a, b in zip(xs, ys, gx, gy,
                                                                        strict=True)]
    return [UavSpec(id=i + 1, start=s, goal=g, speed_mps=spec.speed_mps)
            for i, (s, g) in enumerate(pairs)]


def _agents(spec: GeneratorSpec, rng: np.random.Generator, uavs: list[UavSpec],
            reserved: set[Cell]) -> list[Cell]:
    nx, ny = spec.nx, spec.ny
    taken: set[Cell] = set()
    out: list[Cell] = []

    def put(x: int, y: int) -> bool:
        c = (x, y)
        if 0 <= x < nx and 0 <= y < ny and c not in reserved and c not in taken:
            taken.add(c)
            out.append(c)
            return True
        return False

    if spec.layout == "clustered":
        centres = rng.integers((0, 0), (nx, ny), size=(spec.clusters, 2))
        for _ in range(50 * spec.n_hostile):
            if len(out) >= spec.n_hostile:
                break
            cx, cy = centres[int(rng.integers(spec.clusters))]
            dx, dy = np.rint(rng.normal(0.0, spec.cluster_spread, size=2)).astype(int)
            put(int(cx + dx), int(cy + dy))
    elif spec.layout == "rows":
        per_row = -(-spec.n_hostile // spec.rows)
        for _ in range(spec.rows):
            if len(out) >= spec.n_hostile:
                break
            u = uavs[int(rng.integers(len(uavs)))]
            t = float(rng.uniform(0.15, 0.85))
            x = int(round(u.start[0] + t * (u.goal[0] - u.start[0])))
            yc = int(round(u.start[1] + t * (u.goal[1] - u.start[1])))
            want = min(per_row, spec.n_hostile - len(out))
            y = yc - want // 2
            placed = 0
            for _ in range(4 * ny):
                if placed >= want:
                    break
                placed += put(x, y % ny)
                y += 1
    # whatever a layout could not place (crowded grid) goes anywhere free, uniformly
    missing = spec.n_hostile - len(out)
    if missing > 0:
        free = [(x, y) for y in range(ny) for x in range(nx)
                if (x, y) not in reserved and (x, y) not in taken]
        for i in sorted(rng.choice(len(free), size=missing, replace=False)):
            put(*free[int(i)])
    return sorted(out)
