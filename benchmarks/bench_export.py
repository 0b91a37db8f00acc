"""Export throughput: a skinned animation baked to a .usdc point cache by ``export_animation``
(serial frame loop and overlapped loop) against UsdSkel's own ``UsdSkel.BakeSkinning`` on the
same rig, in frames per second.

    python benchmarks/bench_export.py [--device cpu] [--vertices 100000] [--fps 30] [--repeats 3] [--quick] [--json]

The rig: the Fox of the glTF sample models (``../shared/assets/rigs/gltf/Fox.glb``: 24 joints, up
to 4 influences, the 3.4 s "Survey" clip), its 576 triangles each split into ``s^2`` (a
barycentric grid, ``s`` chosen to reach ``--vertices``) and welded, so the mesh has about 100k
vertices; weights are interpolated barycentrically over the dense ``(n, J)`` weight matrix and
limited to the 4 largest (renormalized). Sampled at 30 fps the clip is 103 frames; the mesh has no
normals, so both sides write points and extent per frame.

Sides, all writing .usdc to the same disk, medians over ``--repeats`` (order rotated):

* ``warpdeform serial``: ``export_animation(..., overlap=False)``: skin a frame, write it, repeat.
* ``warpdeform overlap``: ``export_animation(..., overlap=True)``: skinning of frame i+1 runs while
  frame i is written (a writer thread on the CPU; on CUDA asynchronous launches and copies into
  pinned host buffers while the host writes the previous frame).
* ``usdskel-bake``: the rig written as UsdSkel (``write_skinned_animation``, untimed), then timed:
  ``Usd.Stage.Open``, ``UsdSkel.BakeSkinning(stage.Traverse(), interval)`` over the same frames,
  ``Save()`` to .usdc. Skipped (with a note) where usd-core is missing; ours are still timed.

Fairness check: on a few frames the points of the baked cache and of UsdSkel's bake must agree
(to 1e-5 of the model size, float32 skinning on both sides).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ASSETS = Path(os.environ.get("WARPDEFORM_ASSETS", Path(__file__).resolve().parents[2] / "shared" / "assets"))
FOX = ASSETS / "rigs" / "gltf" / "Fox.glb"


# ---------------------------------------------------------------------------------- the rig
def subdivision_level(face_count: int, vertex_count: int, target: int) -> int:
    """The smallest ``s`` for which splitting every triangle into ``s^2`` gives >= ``target``
    vertices on a closed mesh: ``V + E (s - 1) + F (s - 1)(s - 2) / 2`` with ``E = 3F/2``."""
    s = 1
    while vertex_count + 1.5 * face_count * (s - 1) + face_count * (s - 1) * (s - 2) / 2 < target:
        s += 1
    return s


def upsample_rig(rig: Any, vertex_count: int = 100_000) -> Any:
    """A copy of ``rig`` whose mesh is refined to about ``vertex_count`` vertices.

    Every triangle ``(a, b, c)`` becomes the ``s^2`` triangles of its barycentric grid,
    ``p(i, j) = a + (i/s)(b - a) + (j/s)(c - a)``, ``0 <= i + j <= s``; grid points are welded
    across triangles by position (quantized to 1e-6 of the model size), after welding the input.
    Skin weights are interpolated with the same barycentric coordinates over the dense ``(n, J)``
    matrix, so the refined mesh skins exactly like the coarse one at its old vertices and
    linearly in between, then limited to the rig's ``k`` largest influences (renormalized). The
    rig's skeleton, clips and bind data are shared, normals dropped (the coarse mesh's would be
    wrong on the refined faces; none in the Fox anyway).
    """
    from dataclasses import replace

    from warpdeform import Mesh, limit_influences

    v, f = rig.mesh.vertices, rig.mesh.faces
    J, k = rig.skeleton.joint_count, rig.influence_count
    dense = np.zeros((len(v), J))
    np.add.at(dense, (np.arange(len(v))[:, None].repeat(k, 1), rig.joint_indices), rig.joint_weights)
    scale = float(np.abs(v).max())
    # weld the input first (glTF meshes repeat vertices at UV seams)
    _, first, inverse = np.unique(np.round(v / scale * 1e6).astype(np.int64), axis=0, return_index=True, return_inverse=True)
    v, dense, f = v[first], dense[first], inverse.reshape(-1)[f]
    s = subdivision_level(len(f), len(v), vertex_count)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(s + 1), np.arange(s + 1), indexing="ij"))
    keep = i + j <= s
    i, j = i[keep], j[keep]
    bary = np.stack([s - i - j, i, j], axis=1) / s  # (g, 3) weights of a, b, c per grid point
    index = -np.ones((s + 1, s + 1), dtype=np.int64)
    index[i, j] = np.arange(len(i))
    tri = []
    for a in range(s):
        for b in range(s - a):
            tri.append((index[a, b], index[a + 1, b], index[a, b + 1]))
            if a + b < s - 1:
                tri.append((index[a + 1, b], index[a + 1, b + 1], index[a, b + 1]))
    tri = np.asarray(tri)
    points = np.einsum("gc,fcx->fgx", bary, v[f]).reshape(-1, 3)
    weights = np.einsum("gc,fcj->fgj", bary, dense[f]).reshape(-1, J)
    local_faces = (np.arange(len(f))[:, None, None] * len(i) + tri[None]).reshape(-1, 3)
    _, first, inverse = np.unique(np.round(points / scale * 1e6).astype(np.int64), axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    indices, weights = limit_influences(None, weights[first], k)
    mesh = Mesh(points[first], inverse[local_faces].astype(np.int32))
    return replace(rig, mesh=mesh, joint_indices=indices, joint_weights=weights, normals=None, name=f"{rig.name}_x{s * s}")
