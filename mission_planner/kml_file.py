"""KML 2.2 (OGC 07-147r2) for map features: what Google Earth and QGIS open.

One Document in the OGC namespace `http://www.opengis.net/kml/2.2`, one Folder per feature
kind, one Placemark per feature with its properties as ExtendedData. Coordinates are
`lon,lat,alt` tuples. Altitudes relative to home (mission frames 3 and 6) and to terrain
(10, 11) are written `relativeToGround` (scenarios model no terrain, so home is the
ground), AMSL altitudes `absolute`; fence, cell and path geometry is clamped to the
ground. Rings are closed and counter-clockwise. Output is deterministic and validates
against the OGC schema (ogckml22.xsd; the tests check it).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mission_planner.map_features import MapFeature
from mission_planner.plan_file import atomic_write_text

__all__ = ["KML_NS", "kml_text", "write_kml"]

KML_NS = "http://www.opengis.net/kml/2.2"
_ALTITUDE_MODE = {"home": "relativeToGround", "terrain": "relativeToGround",
                  "amsl": "absolute"}
# KML colours are aabbggrr.
_STYLES = {
    "home": ("ff00ffff", "4000ffff"),
    "mission_item": ("ffff7f00", "40ff7f00"),
    "flight_line": ("ffff7f00", "40ff7f00"),
    "path": ("ff00ff00", "4000ff00"),
    "start": ("ff00ff00", "6000ff00"),
    "goal": ("ffff00ff", "60ff00ff"),
    "fence_polygon": ("ff0000ff", "400000ff"),
    "fence_circle": ("ff0000ff", "400000ff"),
    "breach_return": ("ff0000ff", "400000ff"),
    "rally_point": ("ffffff00", "40ffff00"),
}
_DANGER_BANDS = (0.05, 0.1, 0.2, 0.4)  # style danger0 below 0.05 ... danger4 from 0.4
_DANGER_FILL = ("1a0000ff", "400000ff", "660000ff", "990000ff", "cc0000ff")


def _q(tag: str) -> str:
    return f"{{{KML_NS}}}{tag}"


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    el = ET.SubElement(parent, _q(tag))
    if text is not None:
        el.text = text
    return el


def _style(doc: ET.Element, style_id: str, line: str, fill: str) -> None:
    st = _sub(doc, "Style")
    st.set("id", style_id)
    ls = _sub(st, "LineStyle")
    _sub(ls, "color", line)
    _sub(ls, "width", "2")
    ps = _sub(st, "PolyStyle")
    _sub(ps, "color", fill)


def _value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | dict):
        return json.dumps(v, sort_keys=True)
    return str(v)


def _coordinates(f: MapFeature) -> str:
    alts = f.alts if f.alts is not None and len(f.alts) == len(f.coords) else None
    return " ".join(f"{lon!r},{lat!r},{(alts[i] if alts else 0.0)!r}"
                    for i, (lon, lat) in enumerate(f.coords))


def _style_id(f: MapFeature) -> str:
    if f.kind == "danger":
        p = float(f.properties.get("p_shot", 0.0))
        return f"danger{sum(p >= b for b in _DANGER_BANDS)}"
    return f.kind if f.kind in _STYLES else "path"


def _placemark(folder: ET.Element, f: MapFeature) -> None:
    pm = _sub(folder, "Placemark")
    if f.name:
        _sub(pm, "name", f.name)
    _sub(pm, "styleUrl", f"#{_style_id(f)}")
    data = _sub(pm, "ExtendedData")
    for key, val in [("kind", f.kind), *f.properties.items()]:
        d = _sub(data, "Data")
        d.set("name", key)
        _sub(d, "value", _value(val))
    mode = _ALTITUDE_MODE.get(f.alt_ref) if f.alts is not None else None
    geom = _sub(pm, f.geometry)
    if f.geometry != "Point" and mode is None:
        _sub(geom, "tessellate", "1")
    if mode is not None:
        _sub(geom, "altitudeMode", mode)
    if f.geometry == "Polygon":
        ring = _sub(_sub(geom, "outerBoundaryIs"), "LinearRing")
        _sub(ring, "coordinates", _coordinates(f))
    else:
        _sub(geom, "coordinates", _coordinates(f))


def kml_text(features: Sequence[MapFeature], name: str = "mavplan") -> str:
    """The KML document for `features`, one Folder per kind in order of first appearance.

    Parameters
    ----------
    features
        Map features (see `mission_planner.map_features`).
    name
        The Document's name.

    Returns
    -------
    str, an XML document with declaration.
    """
    ET.register_namespace("", KML_NS)
    root = ET.Element(_q("kml"))
    doc = _sub(root, "Document")
    _sub(doc, "name", name)
    for sid, (line, fill) in _STYLES.items():
        _style(doc, sid, line, fill)
    for i, fill in enumerate(_DANGER_FILL):
        _style(doc, f"danger{i}", "00000000", fill)
    folders: dict[str, ET.Element] = {}
    for f in features:
        if f.kind not in folders:
            folders[f.kind] = _sub(doc, "Folder")
            _sub(folders[f.kind], "name", f.kind)
        _placemark(folders[f.kind], f)
    ET.indent(root, space=" ")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


def write_kml(path: Path | str, features: Sequence[MapFeature], name: str = "mavplan") -> None:
    """Write `features` to `path` atomically (never half a file)."""
    atomic_write_text(Path(path), kml_text(features, name))
