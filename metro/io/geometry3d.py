"""3-D geometry files through open3d: point clouds (PLY / XYZ / PCD) and meshes (STL / PLY).

open3d is imported inside the functions (heavy, optional: ``pip install metro[3d]``). Points
and vertices are in mm; a file in another unit must be converted before (these formats do not
say their unit).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from metro.errors import InputError
from metro.metrology.surface import _open3d

CLOUD_SUFFIXES = (".ply", ".xyz", ".pcd", ".pts", ".xyzn", ".xyzrgb")
MESH_SUFFIXES = (".stl", ".ply", ".obj", ".off")


def read_point_cloud_mm(path: str | Path) -> np.ndarray:
    """Points (n, 3) mm of a PLY / XYZ / PCD file (no ids: these formats have none)."""
    path = Path(path)
    if path.suffix.lower() not in CLOUD_SUFFIXES:
        raise InputError(
            f"not a point cloud file (expected {', '.join(CLOUD_SUFFIXES)})", path=path
        )
    if not path.is_file():
        raise InputError("file not found", path=path)
    o3d = _open3d()
    cloud = o3d.io.read_point_cloud(str(path))
    points = np.asarray(cloud.points, dtype=np.float64)
    if len(points) == 0:
        raise InputError("no points could be read", path=path)
    return points


def read_mesh_mm(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (k, 3) mm, triangles (m, 3) int) of an STL / PLY / OBJ / OFF mesh."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"not a mesh file (expected {', '.join(MESH_SUFFIXES)})", path=path)
    if not path.is_file():
        raise InputError("file not found", path=path)
    o3d = _open3d()
    mesh = o3d.io.read_triangle_mesh(str(path))
    if len(mesh.triangles) == 0:
        raise InputError("no triangles could be read (is it a mesh?)", path=path)
    mesh.remove_duplicated_vertices()  # STL repeats each vertex per triangle
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.triangles, dtype=np.int64)


def write_mesh(path: str | Path, vertices_mm: np.ndarray, triangles: np.ndarray) -> Path:
    """Write a binary STL / PLY mesh (open3d's ASCII keeps 6 digits); normals from the winding."""
    o3d = _open3d()
    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(vertices_mm, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(triangles, dtype=np.int32)),
    )
    mesh.compute_triangle_normals()
    mesh.compute_vertex_normals()
    if not o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False):
        raise InputError("cannot write the mesh", path=path)
    return Path(path)


def write_point_cloud(path: str | Path, points_mm: np.ndarray) -> Path:
    o3d = _open3d()
    cloud = o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(np.asarray(points_mm, dtype=np.float64))
    )
    # Binary: open3d writes ASCII clouds with 6 significant digits, which loses um at 100 mm.
    if not o3d.io.write_point_cloud(str(path), cloud, write_ascii=False):
        raise InputError("cannot write the point cloud", path=path)
    return Path(path)
