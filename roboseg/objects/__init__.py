"""Part-labelled object descriptions and the digital twin's object library.

``get_object(name)`` returns a library object, ``load_object(name=..., path=...)`` a library object or a mesh file
of your own (GLB/GLTF/OBJ, named sub-meshes or materials as parts), ``sample_surface(spec, n, rng)`` its
ground-truth surface with a part index per point (object frame).
"""

from __future__ import annotations

from pathlib import Path

from roboseg.objects.geometry import (SurfaceSample, bounds, center_of_mass, footprint_radius, height, object_mesh,
                                      part_mesh, part_meshes, piece_mesh, sample_surface)
from roboseg.objects.library import get_object, list_objects
from roboseg.objects.placement import random_placement
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec


def load_object(name: str | None = None, path: str | Path | None = None, *, object_name: str | None = None,
                **mesh_options) -> ObjectSpec:
    """A library object by ``name``, or an object loaded from the mesh file at ``path`` — exactly one of them.

    With ``path``, ``object_name`` names the object (default: the file stem) and ``mesh_options`` are passed to
    :func:`roboseg.objects.mesh_loader.load_object_file` (scale, mass_kg, friction, CoACD settings ...).
    """
    if (name is None) == (path is None):
        raise ValueError("load_object needs exactly one of name= (a library object, see `roboseg sim objects`) "
                         f"or path= (a GLB/GLTF/OBJ file); got name={name!r}, path={path!r}")
    if name is not None:
        if mesh_options or object_name is not None:
            extra = sorted(mesh_options) + (["object_name"] if object_name is not None else [])
            raise ValueError(f"options {extra} only apply to path=, not to the library object {name!r}")
        return get_object(name)
    from roboseg.objects.mesh_loader import load_object_file  # coacd is only needed for files

    return load_object_file(path, name=object_name, **mesh_options)


__all__ = ["ConvexPiece", "ObjectSpec", "PartSpec", "SurfaceSample", "get_object", "list_objects", "load_object",
           "sample_surface", "random_placement", "bounds", "height", "footprint_radius", "center_of_mass",
           "piece_mesh", "part_mesh", "part_meshes", "object_mesh"]
