"""Where the processor's new prims go (issue 23): under the defaultPrim, so that a
reference through it keeps every prim and binding. Pure path logic on a Usd.Prim."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pxr import Sdf, Usd

__all__ = ["anchor_path"]


def anchor_path(mesh_prim: Usd.Prim) -> Sdf.Path:
    """The prim under which the output's new prims for ``mesh_prim`` go (its wrinkle
    materials scope and views; issue 23): the mesh's parent, or, for a root
    mesh (typically the defaultPrim itself), the mesh: a scope inside it, so that a
    reference through the defaultPrim keeps every prim and binding (binding targets
    outside a referenced prim's namespace are dropped)."""
    parent = mesh_prim.GetParent()
    return mesh_prim.GetPath() if parent.IsPseudoRoot() else parent.GetPath()
