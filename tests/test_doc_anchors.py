"""Every `docs/NAME.md#anchor` the product cites, and every `(#anchor)` link inside a doc,
names a heading that exists (GitHub's heading slugs), so citations survive doc edits."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CITE = re.compile(r"docs/([a-z_]+\.md)#([a-z0-9_-]+)")
LOCAL = re.compile(r"\]\(#([a-z0-9_-]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(doc: Path) -> set[str]:
    return {slug(line.lstrip("#")) for line in doc.read_text(encoding="utf-8").splitlines()
            if line.startswith("#")}


def test_slug_follows_github() -> None:
    assert slug("Maps: GeoJSON and KML") == "maps-geojson-and-kml"
    assert slug("4. Signing") == "4-signing"
    assert slug("`.plan` (QGroundControl JSON)") == "plan-qgroundcontrol-json"


def test_cited_anchors_exist() -> None:
    files = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    for pkg in ("mission_planner", "mavlink_bridge", "sitl", "mavplan", "benchmarks"):
        files += sorted((REPO / pkg).rglob("*.py"))
    known = {d.name: anchors(d) for d in (REPO / "docs").glob("*.md")}
    missing: list[str] = []
    for f in files:
        text = f.read_text(encoding="utf-8")
        for n, line in enumerate(text.splitlines(), 1):
            for name, anchor in CITE.findall(line):
                if anchor not in known.get(name, set()):
                    missing.append(f"{f.relative_to(REPO)}:{n}: docs/{name}#{anchor}")
            if f.suffix == ".md":
                for anchor in LOCAL.findall(line):
                    if anchor not in anchors(f):
                        missing.append(f"{f.relative_to(REPO)}:{n}: #{anchor}")
    assert not missing, "anchors without a heading:\n" + "\n".join(missing)
