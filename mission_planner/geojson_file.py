"""GeoJSON (RFC 7946) for map features: what QGIS, geojson.io and most GIS tools read.

A FeatureCollection of WGS84 features, positions [lon, lat] (RFC 7946 section 3.1.1: no
CRS member, longitude first), polygon rings closed and counter-clockwise (the right-hand
rule of section 3.1.6). Altitudes are feature properties (`alt_m`, `alt_ref`), not third
position values: RFC 7946 would read those as ellipsoidal heights, and a mission's are
relative to home. Coordinates keep every digit of the degE7 integers (1e-7 degrees, about
1 cm), more than the six decimals RFC 7946 suggests. Output is deterministic.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mission_planner.map_features import MapFeature
from mission_planner.plan_file import atomic_write_text

__all__ = ["feature_collection", "geojson_text", "write_geojson"]


def _geometry(f: MapFeature) -> dict[str, Any]:
    coords = [[lon, lat] for lon, lat in f.coords]
    if f.geometry == "Point":
        return {"type": "Point", "coordinates": coords[0]}
    if f.geometry == "LineString":
        return {"type": "LineString", "coordinates": coords}
    return {"type": "Polygon", "coordinates": [coords]}


def feature_collection(features: Sequence[MapFeature], name: str = "") -> dict[str, Any]:
    """The GeoJSON FeatureCollection object for `features`.

    Parameters
    ----------
    features
        Map features (see `mission_planner.map_features`).
    name
        Written as the collection's foreign member "name" when not empty.

    Returns
    -------
    dict ready for `json.dumps`.
    """
    out: list[dict[str, Any]] = []
    for f in features:
        props = {"kind": f.kind, **f.properties}
        if f.name:
            props["name"] = f.name
        if f.alts is not None:
            props["alt_ref"] = f.alt_ref
        out.append({"type": "Feature", "geometry": _geometry(f), "properties": props})
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": out}
    if name:
        doc["name"] = name
    return doc


def geojson_text(features: Sequence[MapFeature], name: str = "") -> str:
    """The GeoJSON text (sorted keys, no NaN: a NaN parameter is written as null)."""
    return json.dumps(feature_collection(features, name), sort_keys=True, allow_nan=False,
                      separators=(",", ":")) + "\n"


def write_geojson(path: Path | str, features: Sequence[MapFeature], name: str = "") -> None:
    """Write `features` to `path` atomically (never half a file)."""
    atomic_write_text(Path(path), geojson_text(features, name))
