"""ObjectSpec -> a PartNet-Mobility + GAPartNet folder, written whole or not at all.

Files: mobility.urdf (handles merged into their part, as in PartNet-Mobility),
mobility_annotation_gapartnet.urdf (handles as links fixed to their part, as in GAPartNet),
textured_objs/original-<n>.obj (one convex primitive each, in its link's frame) and
textured_objs/materials.mtl, meta.json, semantics.txt, semantics_gapartnet.txt and
link_annotation_gapartnet.json. The folder is written under a hidden temporary name and renamed
into place when complete, so a folder with the object's name is always a complete object.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from vitacman.assets.categories import MODEL_CATS
from vitacman.assets.gapartnet import write_part_annotations, write_semantics
from vitacman.assets.loader import (
    GAPARTNET_LINKS,
    GAPARTNET_SEMANTICS,
    GAPARTNET_URDF,
    META,
    MOBILITY_URDF,
    PROCEDURAL_SOURCE,
    SEMANTICS,
)
from vitacman.assets.mesh import mtl_text, obj_text
from vitacman.assets.procedural.builder import ObjectSpec
from vitacman.assets.urdf import write_urdf

MTL = "materials.mtl"


def temporary_folder(final: Path) -> Path:
    """The hidden folder an object is written to before it is renamed to `final`."""
    return final.with_name(f".{final.name}.partial")


def write_object(spec: ObjectSpec, final: Path, provenance: dict) -> Path:
    """Write `spec` to the new folder `final`, with `provenance` in its meta.json."""
    if final.exists():
        raise FileExistsError(f"{final} exists already")
    tmp = temporary_folder(final)
    if tmp.exists():
        shutil.rmtree(tmp)
    meshes = tmp / "textured_objs"
    meshes.mkdir(parents=True)
    (meshes / MTL).write_text(mtl_text(spec.colors))
    for link, pieces in spec.pieces.items():
        for piece, filename in zip(pieces, spec.mesh_files[link], strict=True):
            (tmp / filename).write_text(obj_text(piece.primitive, piece.material, MTL))
    write_urdf(spec.mobility, tmp / MOBILITY_URDF)
    write_urdf(spec.annotated, tmp / GAPARTNET_URDF)
    write_semantics(tmp / SEMANTICS, list(spec.semantics))
    write_semantics(tmp / GAPARTNET_SEMANTICS, list(spec.gapartnet_semantics))
    links = [row.link for row in spec.gapartnet_semantics]
    write_part_annotations(tmp / GAPARTNET_LINKS, links, spec.parts)
    meta = {
        "model_cat": MODEL_CATS[spec.category],
        "anno_id": spec.object_id,
        "source": PROCEDURAL_SOURCE,
        "vitacman": provenance,
    }
    (tmp / META).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, final)
    return final
