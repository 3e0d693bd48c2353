"""PartNet-Mobility semantics files and GAPartNet link annotations: reading and writing.

`semantics.txt` / `semantics_gapartnet.txt`: one line per link, "<link> <joint kind> <label>"
(e.g. "link_0 hinge rotation_door"). `link_annotation_gapartnet.json`: a list of
{"link_name", "is_gapart", "category", "bbox"}; `bbox` holds the 8 corners (metres, object
frame at rest) of the part's box, the outward face first (corners 0-3), then the face behind it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from vitacman.assets.errors import AssetError

#: GAPartNet's part classes.
PART_CLASSES = (
    "line_fixed_handle",
    "round_fixed_handle",
    "slider_button",
    "hinge_door",
    "slider_drawer",
    "slider_lid",
    "hinge_lid",
    "hinge_knob",
    "hinge_handle",
)
#: The classes that mark a handle (a holdable part).
HANDLE_CLASSES = ("line_fixed_handle", "round_fixed_handle", "hinge_handle")


@dataclass(frozen=True)
class Semantic:
    """One line of a semantics file."""

    link: str
    joint_kind: str
    label: str


@dataclass(frozen=True)
class PartAnnotation:
    """A GAPartNet part: its link, class and (8, 3) box corners, or () when not annotated."""

    link: str
    category: str
    bbox: tuple[tuple[float, float, float], ...] = ()


def read_semantics(path: Path, links: set[str],
                   absent: list[Semantic] | None = None) -> dict[str, Semantic]:
    """link -> Semantic, each link checked against the URDF's `links`: a row naming another
    link raises, or is left out and appended to `absent` when that list is given."""
    if not path.is_file():
        raise AssetError(path, "semantics file not found")
    rows = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split()
        if len(fields) != 3:
            raise AssetError(path, f"line {number}: expected '<link> <joint kind> <label>'")
        row = Semantic(*fields)
        if row.link not in links and absent is not None:
            absent.append(row)
            continue
        if row.link not in links:
            raise AssetError(path, f"line {number}: link {row.link!r} is not in the URDF")
        rows[row.link] = row
    return rows


def read_part_annotations(path: Path, links: set[str]) -> dict[str, PartAnnotation]:
    """link -> PartAnnotation for the links GAPartNet marks as parts (`is_gapart`)."""
    try:
        entries = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise AssetError(path, f"malformed JSON ({err})") from None
    if not isinstance(entries, list):
        raise AssetError(path, "expected a list of link annotations")
    parts = {}
    for entry in entries:
        if not isinstance(entry, dict) or "link_name" not in entry:
            raise AssetError(path, f"an entry has no link_name: {entry!r}")
        link = entry["link_name"]
        if link not in links:
            raise AssetError(path, f"link {link!r} is not in the URDF")
        if not entry.get("is_gapart"):
            continue
        category = entry.get("category", "")
        if category not in PART_CLASSES:
            raise AssetError(path, f"link {link!r} has unknown GAPartNet class {category!r}")
        bbox = tuple(tuple(float(v) for v in corner) for corner in entry.get("bbox", ()))
        if bbox and (len(bbox) != 8 or any(len(c) != 3 for c in bbox)):
            raise AssetError(path, f"link {link!r}: bbox must be 8 corners of 3 numbers")
        parts[link] = PartAnnotation(link, category, bbox)
    return parts


def write_semantics(path: Path, rows: list[Semantic]) -> None:
    path.write_text("".join(f"{r.link} {r.joint_kind} {r.label}\n" for r in rows))


def write_part_annotations(path: Path, links: list[str], parts: dict[str, PartAnnotation]) -> None:
    """One entry per link in `links` order; links absent from `parts` are not GAPartNet parts."""
    entries = []
    for link in links:
        part = parts.get(link)
        entries.append(
            {
                "link_name": link,
                "is_gapart": part is not None,
                "category": part.category if part else "",
                "bbox": [[round(v, 6) + 0.0 for v in c] for c in part.bbox] if part else [],
            }
        )
    path.write_text(json.dumps(entries) + "\n")
