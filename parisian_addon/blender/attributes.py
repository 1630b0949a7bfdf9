"""What the planner stores on the user's data: the names, and reading and writing them.

Every name the add-on gives to a mesh attribute or a custom property is a constant here. Mesh
attributes: the region of every face (``REGION``, INT on faces, may be painted by hand), its
colours (``REGION_COLOR``) and the per-face precision (``SIGMA_COLOR`` colours, ``SIGMA_MM`` the
sigma in millimetres). Custom properties: the sigma range of the colours on the object
(``SIGMA_RANGE``), what automatically tagged regions were tagged for (``REGIONS_TAGGED``), on the result collections and cameras (``PLAN_FOR``, ``SUBNETWORK``,
``CAMERA_INDEX``, ``RESOLUTION``), on temporary render objects (``RENDER_TEMP``).

Colour attributes are FLOAT_COLOR on the face corners, one colour per face: Blender's viewport
shows colour attributes of the point and corner domains only. The subnetworks' colours: their
collections' colour tags (``COLOR_TAGS``) and the theme's colours of those (``subnetwork_rgba``).
"""
from __future__ import annotations

import dataclasses
import json
import zlib

import numpy as np

from ..core import precision, tagging

REGION = "parisian_region"
REGION_COLOR = "parisian_region_color"
REGION_HIGHLIGHT = "parisian_region_highlight"   # one region lit, the others grey (Show Region)
REGIONS_TAGGED = "parisian_regions_tagged"    # object: JSON {settings, checksum} of tagged regions
SIGMA_COLOR = "parisian_sigma"
SIGMA_MM = "parisian_sigma_mm"
SIGMA_RANGE = "parisian_sigma_range_mm"      # object: [lo, hi] of the colour scale, mm
PLAN_FOR = "parisian_plan_for"               # parent collection of a plan: the object's name
SUBNETWORK = "parisian_subnetwork"           # cameras and child collections
CAMERA_INDEX = "parisian_index"              # cameras: index in the report's cameras
RESOLUTION = "parisian_resolution"           # parent collection: the plan's image size
RENDER_TEMP = "parisian_render_temp"         # objects a render adds for itself

REGION_COLORS = [(0.90, 0.30, 0.25), (0.25, 0.60, 0.90), (0.35, 0.80, 0.35), (0.95, 0.75, 0.20),
                 (0.70, 0.40, 0.85), (0.30, 0.85, 0.80), (0.95, 0.50, 0.70), (0.60, 0.55, 0.35)]


def region_color(index):
    """A distinct RGB colour per region (cycles after eight, lighter each cycle)."""
    base = REGION_COLORS[index % len(REGION_COLORS)]
    k = index // len(REGION_COLORS)
    return tuple(min(1.0, c + 0.12 * k) for c in base)


# the collection colour tags of the subnetworks, and the colours of Blender's default theme for
# them (COLOR_01..08)
COLOR_TAGS = [f"COLOR_0{i}" for i in range(1, 9)]
SUBNET_RGBA = [(0.886, 0.376, 0.357, 1), (0.945, 0.639, 0.333, 1), (0.945, 0.863, 0.333, 1),
               (0.482, 0.8, 0.482, 1), (0.365, 0.714, 0.918, 1), (0.553, 0.349, 0.855, 1),
               (0.776, 0.451, 0.722, 1), (0.478, 0.329, 0.255, 1)]


def subnetwork_rgba(sub):
    """The display colour of a subnetwork's cameras (that of its collection's colour tag); grey
    for given cameras (sub < 0)."""
    return SUBNET_RGBA[sub % 8] if sub >= 0 else (0.8, 0.8, 0.8, 1)


# ---------------------------------------------------------------- faces

def face_geometry(me, matrix_world):
    """World-space centroids (F, 3), unit normals (F, 3) and areas (F,) of a mesh's faces under
    ``matrix_world`` (a 4x4 array). Normals transform with the inverse transpose and flip with a
    mirroring matrix; areas are exact for a uniform scale."""
    nf = len(me.polygons)
    c, n, a = np.empty(nf * 3), np.empty(nf * 3), np.empty(nf)
    me.polygons.foreach_get("center", c)
    me.polygons.foreach_get("normal", n)
    me.polygons.foreach_get("area", a)
    M = np.asarray(matrix_world, float)
    L = M[:3, :3]
    c = c.reshape(-1, 3) @ L.T + M[:3, 3]
    nt = n.reshape(-1, 3) @ np.linalg.inv(L)
    if np.linalg.det(L) < 0:
        nt = -nt
    nt /= np.maximum(np.linalg.norm(nt, axis=1, keepdims=True), 1e-300)
    return c, nt, a * abs(np.linalg.det(L)) ** (2.0 / 3.0)


def object_faces(obj):
    """``face_geometry`` of the object's own mesh (no modifiers)."""
    return face_geometry(obj.data, [list(r) for r in obj.matrix_world])


# ---------------------------------------------------------------- regions

def read_regions(me):
    """The mesh's region face attribute (F,) as integers, or None."""
    attr = me.attributes.get(REGION)
    if attr is None or attr.domain != 'FACE' or len(attr.data) != len(me.polygons):
        return None
    values = np.empty(len(me.polygons), np.int64 if attr.data_type == 'INT' else np.float64)
    attr.data.foreach_get("value", values)
    return values.astype(np.int64)


def write_regions(obj, face_region):
    """Store face regions as the integer face attribute on the object's own mesh (when its face
    count matches; topology-changing modifiers keep the regions in memory only). Returns True if
    written."""
    me = obj.data
    if len(me.polygons) != len(face_region):
        return False
    attr = me.attributes.get(REGION)
    if attr is not None and (attr.domain != 'FACE' or attr.data_type != 'INT'):
        me.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = me.attributes.new(REGION, 'INT', 'FACE')
    attr.data.foreach_set("value", np.asarray(face_region, np.int32))
    me.update()
    return True


def _checksum(face_region):
    return zlib.crc32(np.ascontiguousarray(face_region, np.int32).tobytes())


def write_tagged_regions(obj, face_region, settings):
    """Store automatically tagged regions (``write_regions``) with their colours, and record on
    the object that they were tagged for ``settings`` (``tagging.tagging_settings``, and a
    checksum of what was written: see ``stale_tagged_regions``). Returns True if written."""
    if not write_regions(obj, face_region):
        return False
    write_region_colors(obj, face_region)
    obj[REGIONS_TAGGED] = json.dumps({"settings": tagging.tagging_settings(settings),
                                      "checksum": _checksum(face_region)})
    return True


def _tagged_stamp(obj):
    """The stamp ``write_tagged_regions`` stored ({settings, checksum}) when the object's region
    attribute is still the one automatic tagging wrote (not painted over since), else None."""
    stamp = obj.get(REGIONS_TAGGED) if obj is not None else None
    regions = read_regions(obj.data) if stamp is not None else None
    if regions is None:
        return None
    try:
        stamp = json.loads(stamp)
    except (TypeError, ValueError):
        return None
    return stamp if isinstance(stamp, dict) and stamp.get("checksum") == _checksum(regions) \
        else None


def regions_tagged(obj):
    """Whether the object's region attribute is the one automatic tagging wrote (Tag Regions or
    a plan), not painted over since (the checksum ``write_tagged_regions`` stored matches)."""
    return _tagged_stamp(obj) is not None


def stale_tagged_regions(obj, tagging_settings):
    """The settings that differ (name -> (tagged for, now)) when the object's region attribute
    is the one automatic tagging wrote (unchanged since: not painted over) for other settings;
    {} otherwise (painted regions, regions tagged for these settings, no regions)."""
    stamp = _tagged_stamp(obj)
    if stamp is None:
        return {}
    old = stamp.get("settings", {})
    return {k: (old.get(k), v) for k, v in tagging_settings.items() if old.get(k) != v}


def retag_if_stale(obj, settings):
    """(settings, note): with a re-tag when the object's regions are the ones automatic tagging
    wrote (Tag Regions or an earlier plan, not painted over since) for other settings, which
    they were tailored to (the leftover region of the targets that many cameras cannot reach);
    note None when nothing changes. Painted regions are kept as they are."""
    if settings.retag_regions:
        return settings, None
    changed = stale_tagged_regions(obj, tagging.tagging_settings(settings))
    if not changed:
        return settings, None
    what = ", ".join(f"{k.replace('_', ' ')} {_plain(old)} (now {_plain(new)})"
                     for k, (old, new) in list(changed.items())[:3])
    return (dataclasses.replace(settings, retag_regions=True),
            f"the regions of {obj.name!r} were tagged automatically for {what}: tagged again "
            f"for these settings")


def _plain(v):
    if isinstance(v, float):
        return f"{v:g}"
    return "auto" if v is None else str(v)


def write_region_colors(obj, face_region):
    """Region colours on the faces, made the active colour attribute. Returns True if written."""
    rgb = np.array([region_color(int(r)) for r in range(int(np.max(face_region)) + 1)])
    ok = write_face_colors(obj, REGION_COLOR, rgb[np.asarray(face_region, int)])
    if ok:
        set_active_color(obj, REGION_COLOR)
    return ok


# ---------------------------------------------------------------- colours and attributes

def remove_attribute(me, name):
    """Remove every attribute called ``name`` (any domain or type)."""
    old = me.attributes.get(name)
    while old is not None:
        me.attributes.remove(old)
        old = me.attributes.get(name)


def write_face_colors(obj, name, face_rgb, active=True):
    """One colour per face (linear RGB) as a FLOAT_COLOR attribute on the face corners. Returns
    False (and writes nothing) when the face count differs from the mesh's."""
    me = obj.data
    F = len(me.polygons)
    if len(face_rgb) != F:
        return False
    loop_total = np.empty(F, np.int64)
    me.polygons.foreach_get("loop_total", loop_total)
    rgba = np.ones((F, 4), np.float32)
    rgba[:, :3] = face_rgb
    remove_attribute(me, name)
    attr = me.color_attributes.new(name, 'FLOAT_COLOR', 'CORNER')
    attr.data.foreach_set("color", np.repeat(rgba, loop_total, axis=0).ravel())
    if active:
        me.color_attributes.active_color = attr
    me.update()
    return True


def set_active_color(obj, name):
    """Make a colour attribute the active (and rendered) one; False when it does not exist."""
    me = obj.data
    attr = me.color_attributes.get(name)
    if attr is None:
        return False
    me.color_attributes.active_color = attr
    try:
        me.color_attributes.render_color_index = list(me.color_attributes).index(attr)
    except (ValueError, AttributeError, TypeError):
        pass
    me.update()
    return True


# ---------------------------------------------------------------- precision on the mesh

def write_sigma_colors(obj, report, mm_per_unit=None):
    """Colour the object's own mesh by target sigma (``precision.face_sigma_colors``: viridis on
    a log scale, magenta where a target is not reconstructed) as ``SIGMA_COLOR``, made active;
    ``SIGMA_MM`` a FACE float attribute with the sigma in mm of the target each face shows (NaN:
    not reconstructed); the range in mm as the object's ``SIGMA_RANGE``. When the plan's faces
    are not the mesh's own (a modifier changed the topology) every face shows its nearest target.
    Returns "faces" or "nearest": how faces were matched to targets."""
    me = obj.data
    F = len(me.polygons)
    by_face = F == int(report["object"]["n_faces"])
    centers, _, _ = object_faces(obj)
    rgb, rng, face_target = precision.face_sigma_colors(centers, report, by_face)
    mm = mm_per_unit or precision.mm_per_unit(report)
    write_face_colors(obj, SIGMA_COLOR, rgb)
    sig = precision.target_sigmas(report)
    face_mm = np.where(face_target >= 0, sig[np.maximum(face_target, 0)] * mm, np.nan)
    remove_attribute(me, SIGMA_MM)
    me.attributes.new(SIGMA_MM, 'FLOAT', 'FACE').data.foreach_set(
        "value", face_mm.astype(np.float32))
    me.update()
    if rng is not None:
        obj[SIGMA_RANGE] = [rng[0] * mm, rng[1] * mm]
    set_active_color(obj, SIGMA_COLOR)
    return "faces" if by_face else "nearest"


def clear_sigma_colors(obj):
    """Remove the precision attributes and range; the region colours become active again."""
    for name in (SIGMA_COLOR, SIGMA_MM):
        remove_attribute(obj.data, name)
    if SIGMA_RANGE in obj:
        del obj[SIGMA_RANGE]
    set_active_color(obj, REGION_COLOR)
