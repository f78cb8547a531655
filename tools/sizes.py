"""The longest functions and the biggest classes of the product, measured with `ast`.

A function's length is its line span (decorators to last line); a class's size is its line
span and its number of methods. Used to keep "one job per class" honest
(docs/architecture.md): `python tools/sizes.py [--top N] [PATH ...]`.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("mission_planner", "mavlink_bridge", "sitl", "mavplan")


@dataclass(frozen=True)
class Span:
    """One function or class: where it is, how many lines, how many methods (classes)."""

    kind: str  # "function" or "class"
    name: str  # qualified: module:Class.method
    lines: int
    methods: int = 0


def _first_line(node: ast.AST) -> int:
    decos = getattr(node, "decorator_list", [])
    return min([getattr(node, "lineno", 0), *(d.lineno for d in decos)])


def spans_of(source: str, module: str) -> list[Span]:
    """Every function (nested ones included) and class of one module's source."""
    out: list[Span] = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{prefix}{child.name}"
                end = child.end_lineno or child.lineno
                out.append(Span("function", f"{module}:{name}", end - _first_line(child) + 1))
                walk(child, f"{name}.")
            elif isinstance(child, ast.ClassDef):
                name = f"{prefix}{child.name}"
                end = child.end_lineno or child.lineno
                methods = sum(isinstance(c, ast.FunctionDef | ast.AsyncFunctionDef)
                              for c in child.body)
                out.append(Span("class", f"{module}:{name}", end - _first_line(child) + 1,
                                methods))
                walk(child, f"{name}.")
            else:
                walk(child, prefix)

    walk(ast.parse(source), "")
    return out


def measure(paths: list[Path]) -> list[Span]:
    """Spans of every .py file under `paths` (files or folders; generated code skipped)."""
    out: list[Span] = []
    for root in paths:
        files = [root] if root.is_file() else sorted(
            f for f in root.rglob("*.py") if "generated" not in f.parts)  # the dialect's
        for f in files:
            try:
                module = str(f.resolve().relative_to(REPO))
            except ValueError:
                module = str(f)
            out.extend(spans_of(f.read_text("utf-8"), module))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="The longest functions and classes (ast).")
    ap.add_argument("paths", nargs="*", type=Path, help="files or folders (default: the "
                                                        "four packages)")
    ap.add_argument("--top", type=int, default=10, help="how many of each (default 10)")
    args = ap.parse_args(argv)
    if args.top < 1:
        print(f"--top: must be >= 1, got {args.top}", file=sys.stderr)
        return 2
    paths = args.paths or [REPO / p for p in PACKAGES]
    missing = [p for p in paths if not p.exists()]
    if missing:
        print(f"{missing[0]}: no such file or folder", file=sys.stderr)
        return 2
    spans = measure(paths)
    funcs = sorted((s for s in spans if s.kind == "function"), key=lambda s: -s.lines)
    classes = sorted((s for s in spans if s.kind == "class"), key=lambda s: -s.lines)
    print("longest functions (lines):")
    for s in funcs[:args.top]:
        print(f"  {s.lines:5d}  {s.name}")
    print("biggest classes (lines, methods):")
    for s in classes[:args.top]:
        print(f"  {s.lines:5d} {s.methods:4d}  {s.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
