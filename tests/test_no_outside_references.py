"""The product stands alone: no file of it names the team's reference folder or an issue.

A user has the repository, not `../shared` nor the issue tracker, so docs and code comments
cite `docs/...` or the upstream specifications. Tests (this folder) may still read the
shared data where they say why.
"""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PRODUCT = ("mission_planner", "mavlink_bridge", "sitl", "mavplan", "docs", "benchmarks",
           "README.md")
DOCS = ("docs", "README.md")
SKIP_DIRS = {"__pycache__", "generated"}  # generated: the dialect module built at first import
PATTERN = re.compile(r"\.\./shared|MODEL\.md|MAVLINK\.md|\b[Ii]ssues? #?[0-9]+")


def _files(roots: tuple[str, ...]) -> list[Path]:
    out: list[Path] = []
    for name in roots:
        root = REPO / name
        if root.is_file():
            out.append(root)
            continue
        for p in sorted(root.rglob("*")):
            if p.is_file() and not SKIP_DIRS & set(p.relative_to(REPO).parts):
                out.append(p)
    return out


def outside_references(files: list[Path]) -> list[str]:
    """`file:line: text` of every line that names something outside the repository."""
    hits: list[str] = []
    for p in files:
        try:
            text = p.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary files (images, compiled caches) carry no prose
        for n, line in enumerate(text.splitlines(), 1):
            if PATTERN.search(line):
                rel = p.relative_to(REPO) if p.is_relative_to(REPO) else p
                hits.append(f"{rel}:{n}: {line.strip()}")
    return hits


def test_the_check_finds_each_kind_of_reference(tmp_path: Path) -> None:
    bad = tmp_path / "bad.md"
    bad.write_text("fine\nsee ../shared/docs/x\nas MODEL.md says\nMAVLINK.md 1.3\n"
                   "added in issue 8\nsee docs/model.md#habitat\n", encoding="utf-8")
    hits = outside_references([bad])
    assert [h.split(":")[1] for h in hits] == ["2", "3", "4", "5"]


def test_docs_and_readme_name_nothing_outside_the_repository() -> None:
    hits = outside_references(_files(DOCS))
    assert not hits, "outside references:\n" + "\n".join(hits)


def test_product_names_nothing_outside_the_repository() -> None:
    hits = outside_references(_files(PRODUCT))
    assert not hits, f"{len(hits)} outside references:\n" + "\n".join(hits)
