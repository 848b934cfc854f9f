"""A platform's URDF geometry as Pinocchio ``GeometryModel``s (visual and collision).

The platform models never load geometry (a missing mesh never stops a command). For viewers and
collision checks, :func:`geometry_urdf` rewrites the URDF so that every ``<visual>`` (or
``<collision>``) mesh URI names its file here -- ``package://example-robot-data/...`` through
the platform's ``package_dirs`` -- when that file, with its links resolved, lies inside
:func:`mesh_folders` (the URDF's folder and the package folders) and, for a Collada file, so do
its textures; any other mesh (missing, ``/etc/...``, ``../..``) is replaced by a
:data:`MISSING_MESH_BOX`. :func:`geometry_model` hands that text to
``pinocchio.buildGeomFromUrdfString`` against ``platform.model`` (free-flyer root, locked joints
fixed), so ``pinocchio.updateGeometryPlacements`` and the viewers place it on a run's ``q``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["GEOMETRY_KINDS", "MISSING_MESH_BOX", "mesh_folders", "mesh_file", "geometry_urdf",
           "geometry_model"]

#: the URDF elements a geometry model is built from
GEOMETRY_KINDS = ("visual", "collision")
#: box (m) drawn in place of a mesh that does not exist here or lies outside the folders
MISSING_MESH_BOX = "0.2 0.2 0.05"
_COLLADA_IMAGES = "{http://www.collada.org/2005/11/COLLADASchema}library_images"


def mesh_folders(platform: Platform) -> tuple[Path, ...]:
    """The folders meshes may be read from: the URDF's own folder tree and the platform's
    package folders (example-robot-data's), links resolved."""
    folders = [platform.urdf_path.parent, *map(Path, platform.package_dirs)]
    return tuple(folder.resolve() for folder in folders)


def _textures_inside(dae: Path, folders: tuple[Path, ...]) -> bool:
    """True when every texture a Collada file names (``library_images/init_from``, which
    Pinocchio's viewer embeds) is a file inside ``folders``; False too when it cannot parse."""
    from xml.etree import ElementTree

    from ioext_pin.folder_files import inside

    try:
        images = ElementTree.parse(dae).find(_COLLADA_IMAGES)
    except (ElementTree.ParseError, OSError):
        return False
    names = ([e.text or "" for e in images.iter() if "init_from" in e.tag]
             if images is not None else [])
    return all(inside(dae.parent / name, folders) for name in names)


def mesh_file(platform: Platform, uri: str) -> Path | None:
    """The mesh file ``uri`` names when it is a regular file inside :func:`mesh_folders`
    (after resolving every link), and so are a Collada file's textures; None when missing or
    elsewhere (``/etc/...``, ``file:///...``, ``../..``): its bytes would be copied into a
    page."""
    from ioext_pin.folder_files import inside

    found, folders = platform.resolve_mesh(uri), mesh_folders(platform)
    if found is None or not inside(found, folders):
        return None
    if found.suffix.lower() == ".dae" and not _textures_inside(found, folders):
        return None
    return found


def geometry_urdf(platform: Platform, kind: str = "visual") -> tuple[str, list[str]]:
    """The platform's URDF text (a xacro's expansion) with every ``<kind>`` mesh URI resolved
    to its file (:func:`mesh_file`) and a box in place of each other one; returns ``(text,
    missing)``, ``missing`` = ``"link: uri"`` of each replaced mesh."""
    from xml.etree import ElementTree

    from ioext_pin.errors import ConfigError

    if kind not in GEOMETRY_KINDS:
        raise ConfigError(f"geometry kind must be visual or collision, got {kind!r}")
    robot = (ElementTree.fromstring(platform.urdf_text) if platform.urdf_text
             else ElementTree.parse(platform.urdf_path).getroot())
    missing = []
    for link in robot.findall("link"):
        for geometry in link.findall(f"{kind}/geometry"):
            for mesh in geometry.findall("mesh"):
                uri = mesh.get("filename", "")
                found = mesh_file(platform, uri)
                if found is not None:
                    mesh.set("filename", str(found))
                    continue
                missing.append(f"{link.get('name')}: {uri}")
                geometry.remove(mesh)
                ElementTree.SubElement(geometry, "box", size=MISSING_MESH_BOX)
    return ElementTree.tostring(robot, encoding="unicode"), missing


def geometry_model(platform: Platform, kind: str = "visual") -> Any:
    """The ``pinocchio.GeometryModel`` of the platform's ``<kind>`` elements (``"visual"`` or
    ``"collision"``; meshes as in :func:`geometry_urdf`), placed on ``platform.model``'s
    frames (body frame = the root link's)."""
    import pinocchio as pin

    text, _ = geometry_urdf(platform, kind)
    geometry_type = pin.GeometryType.VISUAL if kind == "visual" else pin.GeometryType.COLLISION
    return pin.buildGeomFromUrdfString(platform.model, text, geometry_type)
