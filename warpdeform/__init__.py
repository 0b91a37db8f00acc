"""warpdeform: shape-deformation kernels in NVIDIA Warp.

Space deformation (FFD), skeleton skinning (LBS, DQS), meshless shape matching, surface
deformation with global solves, and USD export. ``import warpdeform`` is cheap: submodules (and
Warp, pxr, trimesh) load on first use of a name.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any

__version__ = "0.1.0"

# public name -> submodule that defines it
_LAZY = {
    "Mesh": "mesh",
    "get_device": "device",
    "to_numpy": "device",
    "to_warp": "device",
    "Twist": "twist",
    "twist": "twist",
    # space deformation
    "Lattice": "ffd",
    "FFD": "ffd",
    "ffd": "ffd",
    # skinning
    "Skinning": "skinning",
    "skin": "skinning",
    "normalize_weights": "skinning",
    "limit_influences": "skinning",
    "quantize_weights": "skinning",
    "Skeleton": "skeleton",
    "Animation": "skeleton",
    # meshless dynamics
    "ShapeMatching": "shape_matching",
    "ShapeMatchingState": "shape_matching",
    "ClusterSet": "shape_matching",
    "lattice_clusters": "shape_matching",
    "Plane": "shape_matching",
    "Sphere": "shape_matching",
    "Box": "shape_matching",
    # rigs and export
    "load_gltf": "io",
    "export_animation": "export",
    "export_many": "batch",
}

_SUBMODULES = {"usd", "mesh", "device", "io", "twist", "cli", "demos", "ffd", "skinning", "skeleton", "shape_matching", "export", "usdskel", "batch"}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(f".{_LAZY[name]}", __name__)
        value = getattr(module, name)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'warpdeform' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(__all__) | _SUBMODULES)


# One-off functions share their module's name (`warpdeform.ffd` the function lives in
# `warpdeform/ffd.py`). Importing the submodule would normally rebind the package attribute to
# the module; keep the public function instead (the module stays reachable in sys.modules, so
# `from warpdeform.ffd import FFD` and `import warpdeform.ffd` work as usual).
_SHADOWED = {name for name, module in _LAZY.items() if name == module}


class _Package(types.ModuleType):
    def __setattr__(self, name: str, value: Any) -> None:
        if name in _SHADOWED and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
