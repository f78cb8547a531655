"""Pure planning computation for mavplan: habitat, danger maps, search, missions.

Nothing in this package opens a socket or starts a thread; the bridge, the SITL and
the daemon build on it.
"""

__all__ = ["__version__"]
__version__ = "0.1.0"
