"""Reading triangle meshes (a CAD model or a reconstructed scan) to measure a scan against.

trimesh (``curvskel[nominal]``) parses the files; this module decides what is
a mesh, cleans it (merged vertices, no degenerate faces, outward winding when
it encloses a volume) and turns every failure into one clear error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import CloudFormatError
from ._common import check_file

__all__ = ["MESH_EXTENSIONS", "is_mesh_file", "read_mesh", "import_trimesh"]

#: Extensions that are always triangle meshes; a ``.ply`` is one when it has faces.
MESH_EXTENSIONS = (".stl", ".obj", ".off", ".glb", ".gltf")
_PLY_HEADER_LIMIT = 1 << 16


def import_trimesh():
    """trimesh, or an ImportError that names the extra to install."""
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "reading a mesh reference needs trimesh: pip install 'curvskel[nominal]'"
        ) from exc
    return trimesh


def _ply_face_count(path: Path) -> int:
    """The ``element face N`` count of a PLY header (0 without one)."""
    with open(path, "rb") as fh:
        head = fh.read(_PLY_HEADER_LIMIT)
    end = head.find(b"end_header")
    for line in head[: end if end >= 0 else len(head)].splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
            try:
                return int(parts[2])
            except ValueError:
                return 0
    return 0


def is_mesh_file(path) -> bool:
    """Whether ``path`` holds a triangle mesh: STL, OBJ, OFF, glTF, or a PLY with faces."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in MESH_EXTENSIONS:
        return True
    return suffix == ".ply" and p.is_file() and _ply_face_count(p) > 0


def read_mesh(path):
    """Read a triangle mesh with trimesh, cleaned for distance queries.

    Parameters
    ----------
    path : str or os.PathLike
        STL, OBJ, OFF, glTF, or PLY with faces (a scene's meshes are joined).

    Returns
    -------
    trimesh.Trimesh
        Vertices merged, degenerate and duplicate faces removed, faces wound
        consistently with their neighbours; a watertight mesh is wound so that
        its face normals point outwards. Coordinates are taken as they are, in
        the scan's units (a mesh file has none).

    Raises
    ------
    CloudFormatError
        If the file is missing, cannot be parsed, or has no faces (a point
        cloud: pass it as a cloud reference instead).
    ImportError
        Without trimesh (``pip install 'curvskel[nominal]'``).
    """
    p = check_file(path)
    trimesh = import_trimesh()
    try:
        mesh = trimesh.load(str(p), force="mesh", process=True)
    except Exception as exc:  # whatever the parser raises, one line naming the file
        raise CloudFormatError(
            f"{str(path)!r}: cannot read it as a triangle mesh ({type(exc).__name__}: {exc})"
        ) from None
    faces = getattr(mesh, "faces", None)
    if faces is None or len(faces) == 0:
        raise CloudFormatError(
            f"{str(path)!r} has no triangle faces (it is a point cloud, not a mesh); "
            "a cloud reference is read as points: save it as .ply without faces, "
            ".pcd or .xyz"
        )
    return clean_mesh(mesh, name=str(path))


def clean_mesh(mesh, *, name: str = "the mesh"):
    """A copy of ``mesh`` without degenerate or duplicate faces, outward-wound when watertight."""
    import_trimesh()
    mesh = mesh.copy()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise CloudFormatError(f"{name} has no triangle with a non-zero area")
    if not np.isfinite(mesh.vertices).all():
        raise CloudFormatError(f"{name} has non-finite vertex coordinates")
    if not mesh.is_winding_consistent:
        # faces wound both ways would flip the sign from face to face: make them agree
        # with their neighbours (trimesh keeps the majority's orientation)
        from trimesh.repair import fix_winding

        fix_winding(mesh)
    if mesh.is_watertight and mesh.is_winding_consistent and mesh.volume < 0:
        mesh.invert()  # inside out: the normals must point out of the part
    return mesh
