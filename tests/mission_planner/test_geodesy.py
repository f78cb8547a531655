"""Grid georeference against pyproj.Geod (an independent geodesic solver, same ellipsoid)."""

from __future__ import annotations

import numpy as np
import pytest
from pyproj import Geod

from mission_planner.geodesy import GridGeoref, georef_for, path_length_m
from mission_planner.scenario import Grid

GEOD = Geod(ellps="WGS84")
LATS = (0.0, 47.0, -70.0)
HEADINGS = (0.0, 33.0, 270.0)


def big_grid(lat: float, heading: float) -> Grid:
    # 50 km x 50 km: 500 x 500 cells of 100 m
    return Grid(nx=500, ny=500, cell_size_m=100.0, origin_lat=lat, origin_lon=8.5,
                heading_deg=heading)


def sample_cells() -> tuple[np.ndarray, np.ndarray]:
    xs, ys = np.meshgrid(np.r_[np.arange(0, 500, 13), 499], np.r_[np.arange(0, 500, 17), 499])
    return xs.ravel().astype(float), ys.ravel().astype(float)


@pytest.mark.parametrize("lat", LATS)
@pytest.mark.parametrize("heading", HEADINGS)
def test_cell_centre_matches_geodesic_from_corner(lat: float, heading: float) -> None:
    grid = big_grid(lat, heading)
    ref = GridGeoref(grid)
    x, y = sample_cells()
    la, lo = ref.grid_to_latlon(x + 0.5, y + 0.5)
    # the same point by azimuth/distance from the corner, computed by Geod
    gx, gy = (x + 0.5) * 100.0, (y + 0.5) * 100.0
    h = np.radians(heading)
    east = gx * np.cos(h) + gy * np.sin(h)
    north = -gx * np.sin(h) + gy * np.cos(h)
    az = np.degrees(np.arctan2(east, north))
    dist = np.hypot(east, north)
    lo2, la2, _ = GEOD.fwd(np.full_like(dist, 8.5), np.full_like(dist, lat), az, dist)
    _, _, err = GEOD.inv(lo, la, lo2, la2)
    assert err.max() < 0.01  # 1 cm


@pytest.mark.parametrize("lat", LATS)
@pytest.mark.parametrize("heading", HEADINGS)
def test_round_trip_under_a_millimetre(lat: float, heading: float) -> None:
    ref = GridGeoref(big_grid(lat, heading))
    rng = np.random.default_rng(7)
    u = rng.uniform(0, 500, 2000)
    v = rng.uniform(0, 500, 2000)
    la, lo = ref.grid_to_latlon(u, v)
    u2, v2 = ref.latlon_to_grid(la, lo)
    assert (np.hypot(u2 - u, v2 - v) * 100.0).max() < 1e-3


@pytest.mark.parametrize("heading", HEADINGS)
def test_grid_y_axis_points_heading_clockwise_from_north(heading: float) -> None:
    ref = GridGeoref(big_grid(47.0, heading))
    la0, lo0 = ref.grid_to_latlon(0.0, 0.0)
    la1, lo1 = ref.grid_to_latlon(0.0, 10.0)
    az, _, dist = GEOD.inv(float(lo0), float(la0), float(lo1), float(la1))
    assert dist == pytest.approx(1000.0, abs=1e-3)
    assert (az - heading + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-6)


def test_grid_x_axis_is_ninety_degrees_right_of_y() -> None:
    ref = GridGeoref(big_grid(0.0, 33.0))
    la0, lo0 = ref.grid_to_latlon(0.0, 0.0)
    la1, lo1 = ref.grid_to_latlon(10.0, 0.0)
    az, _, _ = GEOD.inv(float(lo0), float(la0), float(lo1), float(la1))
    assert az == pytest.approx(123.0, abs=1e-6)


def test_cell_of_inverts_cell_center_and_rejects_outside() -> None:
    ref = GridGeoref(big_grid(-70.0, 270.0))
    for cell in [(0, 0), (499, 499), (123, 7), (3, 480)]:
        assert ref.cell_of(*ref.cell_center(cell)) == cell
    assert ref.cell_of(*ref.corner_latlon(-0.5, 3.5)) is None
    assert ref.cell_of(*ref.corner_latlon(250.0, 500.5)) is None


def test_path_length_is_geodesic_length_of_centres() -> None:
    grid = Grid(nx=100, ny=100, cell_size_m=50.0, origin_lat=47.0, origin_lon=8.0)
    path = [(i, 10) for i in range(0, 41)] + [(40 + i, 10 + i) for i in range(1, 11)]
    length = path_length_m(georef_for(grid), path)
    assert length == pytest.approx(40 * 50.0 + 10 * 50.0 * np.sqrt(2), rel=1e-6)


def test_metres_cells_conversion() -> None:
    ref = GridGeoref(Grid(nx=10, ny=10, cell_size_m=40.0, origin_lat=1.0, origin_lon=2.0))
    assert ref.metres_to_cells(100.0) == 2.5
    assert ref.cells_to_metres(2.5) == 100.0


def test_georef_for_is_cached_per_grid() -> None:
    g = Grid(nx=10, ny=10, cell_size_m=40.0, origin_lat=1.0, origin_lon=2.0)
    assert georef_for(g) is georef_for(Grid(10, 10, 40.0, 1.0, 2.0))
