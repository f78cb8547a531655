"""Grid <-> WGS84, as docs/model.md#habitat fixes it.

The grid lives on an azimuthal equidistant plane centred on the south-west corner of
cell (0, 0), rotated so that grid +y points `heading_deg` clockwise from true north.
Distances and azimuths from the corner are therefore exact geodesics, which is what
makes a 50 km grid still agree with pyproj.Geod to the centimetre. Transformers are
built once per grid and reused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from pyproj import CRS, Geod, Transformer

from mission_planner.scenario import Cell, Grid

WGS84 = Geod(ellps="WGS84")
FloatArray = npt.NDArray[np.float64]


class GridGeoref:
    """Continuous grid coordinates (u, v) in cell units; cell (x, y) spans [x, x+1) x [y, y+1)."""

    def __init__(self, grid: Grid) -> None:
        self.grid = grid
        crs = CRS.from_proj4(
            f"+proj=aeqd +lat_0={grid.origin_lat!r} +lon_0={grid.origin_lon!r} "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        self._to_geo = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        self._from_geo = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        h = math.radians(grid.heading_deg)
        self._cos = math.cos(h)
        self._sin = math.sin(h)

    # grid frame (metres) <-> local east/north (metres)
    def grid_m_to_en(self, gx: FloatArray, gy: FloatArray) -> tuple[FloatArray, FloatArray]:
        east = gx * self._cos + gy * self._sin
        north = -gx * self._sin + gy * self._cos
        return east, north

    def en_to_grid_m(self, east: FloatArray, north: FloatArray) -> tuple[FloatArray, FloatArray]:
        gx = east * self._cos - north * self._sin
        gy = east * self._sin + north * self._cos
        return gx, gy

    def grid_to_latlon(self, u: npt.ArrayLike, v: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Grid coordinates (cell units) to (lat, lon) degrees, vectorised."""
        s = self.grid.cell_size_m
        east, north = self.grid_m_to_en(np.asarray(u, float) * s, np.asarray(v, float) * s)
        lon, lat = self._to_geo.transform(east, north)
        return np.asarray(lat, float), np.asarray(lon, float)

    def latlon_to_grid(self, lat: npt.ArrayLike,
                       lon: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(lat, lon) degrees to grid coordinates in cell units, vectorised."""
        east, north = self._from_geo.transform(np.asarray(lon, float), np.asarray(lat, float))
        gx, gy = self.en_to_grid_m(np.asarray(east, float), np.asarray(north, float))
        s = self.grid.cell_size_m
        return gx / s, gy / s

    def cell_center(self, cell: Cell) -> tuple[float, float]:
        lat, lon = self.grid_to_latlon(cell[0] + 0.5, cell[1] + 0.5)
        return float(lat), float(lon)

    def cell_centers(self, cells: Sequence[Cell]) -> tuple[FloatArray, FloatArray]:
        arr = np.asarray(cells, float).reshape(-1, 2)
        return self.grid_to_latlon(arr[:, 0] + 0.5, arr[:, 1] + 0.5)

    def cell_of(self, lat: float, lon: float) -> Cell | None:
        """The cell under a position, or None outside the grid."""
        u, v = self.latlon_to_grid(lat, lon)
        x, y = math.floor(float(u)), math.floor(float(v))
        return (x, y) if self.grid.contains((x, y)) else None

    def metres_to_cells(self, metres: float) -> float:
        return metres / self.grid.cell_size_m

    def cells_to_metres(self, cells: float) -> float:
        return cells * self.grid.cell_size_m

    def corner_latlon(self, u: float, v: float) -> tuple[float, float]:
        lat, lon = self.grid_to_latlon(u, v)
        return float(lat), float(lon)


def geodesic_length_m(lats: Sequence[float], lons: Sequence[float]) -> float:
    """Length of a polyline of WGS84 positions along the geodesics between them."""
    if len(lats) < 2:
        return 0.0
    _, _, dist = WGS84.inv(lons[:-1], lats[:-1], lons[1:], lats[1:])
    return float(np.sum(dist))


def path_length_m(georef: GridGeoref, path: Sequence[Cell]) -> float:
    """Geodesic length of a flown cell path (centre to centre)."""
    if len(path) < 2:
        return 0.0
    lats, lons = georef.cell_centers(path)
    return geodesic_length_m(list(lats), list(lons))


@lru_cache(maxsize=64)
def georef_for(grid: Grid) -> GridGeoref:
    """One georeference per grid, built once (Transformers are not free)."""
    return GridGeoref(grid)
