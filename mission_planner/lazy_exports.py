"""Public names of a package imported on first use (PEP 562), so that `import
mission_planner` (or the bridge, or the SITL) stays cheap: the numba kernels and the dialect
load only when a function that needs them is first looked up.
"""

from __future__ import annotations

import functools
import importlib
import sys
import types
from collections.abc import Callable
from typing import Any


class _Package(types.ModuleType):
    """A package whose public functions may share a name with a submodule
    (`mission_planner.simulate`): importing the submodule must not replace the function."""

    _lazy_exports: dict[str, str]

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and name in self.__dict__.get(
                "_lazy_exports", {}):
            return  # the submodule stays reachable through sys.modules and `from ... import`
        super().__setattr__(name, value)


def lookup(package: str, where: dict[str, str], name: str) -> Any:
    """`package`'s public `name`, imported from the submodule `where` maps it to and kept
    in the package (PEP 562 `__getattr__`; for a package that must not import this one
    until a name is looked up, such as `sitl` under the pytest plugin).

    Raises
    ------
    AttributeError
        `name` is not in `where`.
    """
    sub = where.get(name)
    if sub is None:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{package}.{sub}"), name)
    sys.modules[package].__dict__[name] = value
    return value


def names(package: str, where: dict[str, str]) -> list[str]:
    """`dir(package)`: what it holds and what it exports lazily."""
    return sorted(set(sys.modules[package].__dict__) | set(where))


def install(package: str, where: dict[str, str]) -> tuple[Callable[[str], Any],
                                                          Callable[[], list[str]]]:
    """Make `package` export each name of `where` from the submodule it maps to.

    Returns the module's `__getattr__` and `__dir__`.
    """
    module = sys.modules[package]
    module.__dict__["_lazy_exports"] = where
    module.__class__ = _Package
    return functools.partial(lookup, package, where), functools.partial(names, package, where)
