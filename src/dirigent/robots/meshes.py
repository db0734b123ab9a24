"""Mesh files for robot folders: copied as they are when MuJoCo reads them (STL, OBJ), converted once to
binary STL otherwise (Collada .dae, with trimesh + pycollada), and measured (bounds, vertices)."""

from __future__ import annotations

import functools
import shutil
from pathlib import Path

import numpy as np

READABLE = (".stl", ".obj")  # what MuJoCo loads directly


def load_mesh(path: Path):
    """A trimesh.Trimesh of the file (scenes flattened into one mesh in the file's own units); cached, so
    do not modify it."""
    p = Path(path).resolve()
    return _load(str(p), p.stat().st_mtime_ns)


@functools.lru_cache(maxsize=512)
def _load(path: str, mtime: int):
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as e:  # trimesh raises assorted types per format
        raise ValueError(f"{path}: cannot read the mesh: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) == 0:
        raise ValueError(f"{path}: the mesh has no triangles")
    return mesh


def face_count(path: Path) -> int:
    return len(load_mesh(path).faces)


def bring(src: Path, dest: Path, max_faces: int | None = None) -> Path:
    """`src` as `dest`: copied (STL / OBJ within `max_faces`), else converted to binary STL and decimated
    to `max_faces` (quadric decimation: rendering time grows with the faces); returns the path written."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    if src.suffix.lower() in READABLE and (max_faces is None or face_count(src) <= max_faces):
        shutil.copyfile(src, dest)
        return dest
    mesh = load_mesh(src)
    if max_faces is not None and len(mesh.faces) > max_faces:
        mesh = mesh.simplify_quadric_decimation(face_count=max_faces)
    out = dest.with_suffix(".stl")
    mesh.export(str(out), file_type="stl")
    return out


def vertices(path: Path, scale: np.ndarray | None = None) -> np.ndarray:
    """[N, 3] float64 vertices of a mesh file, times `scale` (per axis)."""
    v = np.asarray(load_mesh(path).vertices, dtype=np.float64)
    return v * (np.ones(3) if scale is None else np.asarray(scale, dtype=np.float64))
