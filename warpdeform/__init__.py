"""warpdeform: shape-deformation kernels in NVIDIA Warp.

Space deformation (FFD), skeleton skinning (LBS, DQS), meshless shape matching, surface
deformation with global solves, and USD export. ``import warpdeform`` is cheap: subpackages (and
Warp, pxr, trimesh) load on first use of a name.

Every public name has one canonical home in a family subpackage (``warpdeform.space``,
``warpdeform.skinning``, ...) and is re-exported here: ``wd.FFD`` is
``warpdeform.space.freeform.FFD``.
"""

from __future__ import annotations

from .core.lazy import lazy_exports

__version__ = "0.1.0"

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        # core and geometry
        "get_device": "core.device",
        "to_numpy": "core.device",
        "to_warp": "core.device",
        "set_cpu_threads": "core.launch",
        "Mesh": "geometry.mesh",
        "TetMesh": "geometry.tetmesh",
        # global solves
        "factorize": "linalg.solvers",
        "MinQuadWithFixed": "linalg.quadratic",
        # space deformation
        "Twist": "space.twisting",
        "twist": "space.twisting",
        "Lattice": "space.freeform",
        "FFD": "space.freeform",
        "ffd": "space.freeform",
        "Cage": "space.cage",
        "CageDeformer": "space.cage",
        # skinning
        "Skinning": "skinning.blend",
        "skin": "skinning.blend",
        "normalize_weights": "skinning.blend",
        "limit_influences": "skinning.blend",
        "quantize_weights": "skinning.blend",
        "Skeleton": "skinning.skeleton",
        "Animation": "skinning.skeleton",
        "SkinningDecomposition": "skinning.decomposition",
        "bone_heat_weights": "skinning.bone_heat",
        "skeleton_bone_heat_weights": "skinning.bone_heat",
        # meshless dynamics
        "ShapeMatching": "dynamics.model",
        "ShapeMatchingState": "dynamics.model",
        "ClusterSet": "dynamics.clusters",
        "lattice_clusters": "dynamics.clusters",
        "Plane": "dynamics.colliders",
        "Sphere": "dynamics.colliders",
        "Box": "dynamics.colliders",
        # surface deformation
        "LaplacianEditing": "surface.laplacian_editing",
        "ARAP": "surface.arap",
        "EigenDeformation": "surface.eigen",
        "fair": "surface.fairing",
        "ARAP2D": "surface.arap2d",
        "triangulate_polygon": "surface.arap2d",
        "RotationInvariantCoordinates": "surface.rotation_invariant",
        "VolumetricGraphLaplacian": "surface.volumetric_graph",
        "Camera": "surface.sketch",
        "SilhouetteSketch": "surface.sketch",
        "silhouette_edit": "surface.sketch",
        "DeltaMush": "surface.delta_mush",
        "apply_delta_mush": "surface.delta_mush",
        "willmore_energy": "surface.energies",
        "bending_energy": "surface.energies",
        "stretching_energy": "surface.energies",
        # rigs and export
        "load_gltf": "io.gltf",
        "export_animation": "pipeline.export",
        "export_many": "pipeline.batch",
    },
    submodules=(
        "core",
        "geometry",
        "linalg",
        "space",
        "skinning",
        "surface",
        "dynamics",
        "usd",
        "io",
        "pipeline",
        "cli",
        "demos",
        "kernels",
    ),
)
__all__ = [*__all__, "__version__"]
