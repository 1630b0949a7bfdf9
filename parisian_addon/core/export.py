"""Exports of a plan report (docs/design.md, "Reports") to the formats other tools read, and reading a plan back.

Pure numpy and json: every function takes the report dict that ``report.build_report`` returns
(or that ``load_plan`` reads back from a plan JSON). See ``docs/exports.md`` for the conventions.

- COLMAP text model (``write_colmap``): ``cameras.txt`` (PINHOLE fx fy cx cy, one camera per
  distinct intrinsics and image size), ``images.txt`` (world-to-camera rotation as a quaternion
  QW QX QY QZ and translation, OpenCV frame, then the 2D points: every target observation with
  its exact projection), ``points3D.txt`` (the targets that have a covariance, i.e. observed at
  least twice, with their tracks). COLMAP's pixel origin is the top-left corner of the image,
  the same as the planner's, so intrinsics and projections are written unchanged.
  Ids: camera ids from 1, image id = camera index + 1, point id = target index + 1.
- NeRF ``transforms.json`` (``write_nerf``): instant-ngp / nerfstudio conventions,
  ``transform_matrix`` = Blender camera-to-world (``matrix_world``: camera looks down -Z, +Y up,
  the OpenGL frame these tools expect).
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import uuid

import numpy as np

from .precision import precision_colors
from .report import FORMAT

SUPPORTED_VERSIONS = (1,)
IMAGE_EXT = ".png"
DEFAULT_IMAGE_DIR = "images"  # where transforms.json points when no render folder is given


# ---------------------------------------------------------------- names and small helpers

def _safe(text):
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)) or "camera"


def image_name(camera, ext=IMAGE_EXT):
    """File name of the image of one camera entry: ``<name>_sub<j>.png`` (``<name>_given.png``
    for a camera given by the user, subnetwork -1). Shared by the renderer and the exports."""
    sub = int(camera.get("subnetwork", -1))
    tag = f"sub{sub}" if sub >= 0 else "given"
    return f"{_safe(camera['name'])}_{tag}{ext}"


def _num(v):
    """A float written so that it reads back to the same double."""
    return repr(float(v))


def rotation_to_quaternion(R):
    """Unit quaternion (w, x, y, z), w >= 0, of a 3x3 rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = np.trace(R)
    cands = [1.0 + tr, 1.0 + 2 * R[0, 0] - tr, 1.0 + 2 * R[1, 1] - tr, 1.0 + 2 * R[2, 2] - tr]
    k = int(np.argmax(cands))
    s = 2.0 * math.sqrt(max(cands[k], 0.0))  # = 4 |q_k|
    if k == 0:
        q = [s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        q = [(R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s]
    else:
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def camera_pose_cv(camera):
    """World-to-camera R (3x3) and t (3) in the OpenCV frame of a report camera entry, from its
    ``matrix_world`` (Blender camera-to-world), object scale removed."""
    M = np.asarray(camera["matrix_world"], float)
    rot = M[:3, :3] / np.linalg.norm(M[:3, :3], axis=0)
    R = np.diag([1.0, -1.0, -1.0]) @ rot.T
    return R, -R @ M[:3, 3]


def _project(P, X):
    x = np.asarray(P, float) @ np.append(np.asarray(X, float), 1.0)
    return x[:2] / x[2], x[2]


def with_render_cameras(report, images):
    """A shallow copy of the report whose cameras carry the intrinsics, size, pose and P of the
    rendered images (``render_plan(...)["images"]`` or cameras.json's ``images``, matched by
    camera name), so exports describe the images actually rendered (``--render-resolution``)."""
    by_name = {im["camera"]: im for im in images}
    cams = []
    for c in report["cameras"]:
        im = by_name.get(c["name"])
        c = dict(c)
        if im is not None:
            for k in ("K", "width", "height", "matrix_world", "P"):
                c[k] = im[k]
            c["location"] = [float(v) for v in np.asarray(im["matrix_world"], float)[:3, 3]]
        cams.append(c)
    out = dict(report)
    out["cameras"] = cams
    return out


# ---------------------------------------------------------------- COLMAP

def colmap_model(report):
    """The COLMAP reconstruction of a plan as plain data.

    Returns a dict with ``cameras`` ({camera_id: (width, height, fx, fy, cx, cy)}), ``images``
    (list of dicts: image_id, camera_id, name, qvec, tvec, points2D [(x, y, point3D_id or -1)])
    and ``points3D`` (list of dicts: point3D_id, xyz, rgb, error, track [(image_id, point2D_idx)],
    target). Only targets with a covariance (at least two observations, non-parallel rays)
    become 3D points; observations of the other targets are 2D points with id -1. (An
    observation that projects outside its image, possible only after ``with_render_cameras``
    with another aspect ratio, is left out.)
    """

    cams = report["cameras"]
    cameras, cam_ids, images = {}, [], []
    for c in cams:
        K = np.asarray(c["K"], float)
        key = (int(c["width"]), int(c["height"]), float(K[0, 0]), float(K[1, 1]),
               float(K[0, 2]), float(K[1, 2]))
        if abs(K[0, 1]) > 1e-12 * K[0, 0]:
            raise ValueError(f"camera {c['name']!r} has a skewed K: PINHOLE cannot hold it")
        cid = next((i for i, v in cameras.items() if v == key), None)
        if cid is None:
            cid = len(cameras) + 1
            cameras[cid] = key
        cam_ids.append(cid)
    for i, c in enumerate(cams):
        R, t = camera_pose_cv(c)
        images.append({"image_id": i + 1, "camera_id": cam_ids[i], "name": image_name(c),
                       "qvec": rotation_to_quaternion(R), "tvec": t, "points2D": []})
    targets = report["targets"]
    sig = np.array([t.get("sigma_total") if t.get("covariance") is not None else np.nan
                    for t in targets], float)
    rgb = np.round(255 * precision_colors(sig)).astype(int)
    points = []
    for ti, t in enumerate(targets):
        seen = []
        for o in t["observations"]:
            j = int(o["camera"])
            (x, y), depth = _project(cams[j]["P"], t["position"])
            if depth > 0 and 0 <= x <= cams[j]["width"] and 0 <= y <= cams[j]["height"]:
                seen.append((j, x, y))  # (always, unless the images were resized to a new aspect)
        is_point = t.get("covariance") is not None and len(seen) >= 2
        pid = ti + 1 if is_point else -1
        track = []
        for j, x, y in seen:
            img = images[j]
            track.append((img["image_id"], len(img["points2D"])))
            img["points2D"].append((x, y, pid))
        if is_point:
            points.append({"point3D_id": pid, "xyz": np.asarray(t["position"], float),
                           "rgb": rgb[ti], "error": 0.0, "track": track, "target": ti})
    return {"cameras": cameras, "images": images, "points3D": points}


def write_colmap(report, out_dir):
    """Write ``cameras.txt``, ``images.txt`` and ``points3D.txt`` into ``out_dir`` (created if
    needed). Returns the three paths."""
    model = colmap_model(report)
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, n) for n in ("cameras.txt", "images.txt", "points3D.txt")]
    src = f"# Parisian Camera Planner: object {report['object']['name']}, method " \
          f"{report['settings'].get('method')}\n"
    with open(paths[0], "w") as f:
        f.write("# Camera list with one line of data per camera:\n"
                "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                f"# Number of cameras: {len(model['cameras'])}\n" + src)
        for cid, (w, h, fx, fy, cx, cy) in model["cameras"].items():
            f.write(f"{cid} PINHOLE {w} {h} {_num(fx)} {_num(fy)} {_num(cx)} {_num(cy)}\n")
    n_obs = sum(len(im["points2D"]) for im in model["images"])
    with open(paths[1], "w") as f:
        f.write("# Image list with two lines of data per image:\n"
                "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
                f"# Number of images: {len(model['images'])}, mean observations per image: "
                f"{n_obs / max(len(model['images']), 1):g}\n" + src)
        for im in model["images"]:
            q, t = im["qvec"], im["tvec"]
            f.write(" ".join([str(im["image_id"]), *map(_num, q), *map(_num, t),
                              str(im["camera_id"]), im["name"]]) + "\n")
            f.write(" ".join(f"{_num(x)} {_num(y)} {pid}" for x, y, pid in im["points2D"]) + "\n")
    with open(paths[2], "w") as f:
        n = len(model["points3D"])
        mean_track = sum(len(p["track"]) for p in model["points3D"]) / max(n, 1)
        f.write("# 3D point list with one line of data per point:\n"
                "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
                f"# Number of points: {n}, mean track length: {mean_track:g}\n" + src)
        for p in model["points3D"]:
            track = " ".join(f"{i} {k}" for i, k in p["track"])
            f.write(" ".join([str(p["point3D_id"]), *map(_num, p["xyz"]),
                              *(str(int(v)) for v in p["rgb"]), _num(p["error"]), track]) + "\n")
    return paths


# ---------------------------------------------------------------- NeRF

def nerf_transforms(report, image_dir=None, json_dir="."):
    """The ``transforms.json`` dict. ``image_dir``: the folder holding the rendered images (as
    given to ``--render``); None means an ``images`` folder next to the json. File paths are
    written relative to ``json_dir`` (the json's folder)."""
    cams = report["cameras"]
    if not cams:
        raise ValueError("the plan has no cameras to export")
    if image_dir is None:
        rel_dir = DEFAULT_IMAGE_DIR
    else:
        rel_dir = os.path.relpath(os.path.abspath(image_dir), os.path.abspath(json_dir))
    def intr(c):
        K = np.asarray(c["K"], float)
        w, h = int(c["width"]), int(c["height"])
        return {"camera_angle_x": 2.0 * math.atan(w / (2.0 * K[0, 0])),
                "camera_angle_y": 2.0 * math.atan(h / (2.0 * K[1, 1])),
                "fl_x": float(K[0, 0]), "fl_y": float(K[1, 1]),
                "cx": float(K[0, 2]), "cy": float(K[1, 2]), "w": w, "h": h}
    per = [intr(c) for c in cams]
    shared = all(p == per[0] for p in per)
    out = dict(per[0]) if shared else {}
    out.update({"camera_model": "OPENCV", "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
                "frames": []})
    for c, p in zip(cams, per):
        frame = {"file_path": os.path.normpath(os.path.join(rel_dir, image_name(c))).replace(os.sep, "/"),
                 "transform_matrix": np.asarray(c["matrix_world"], float).tolist(),
                 "camera": c["name"], "subnetwork": int(c["subnetwork"])}
        if not shared:
            frame.update(p)
        out["frames"].append(frame)
    return out


def write_nerf(report, path, image_dir=None):
    """Write ``transforms.json`` at ``path``; see ``nerf_transforms``. Relative image paths are
    computed against the folder of ``path`` (a temporary file in the same folder is fine)."""
    data = nerf_transforms(report, image_dir, os.path.dirname(os.path.abspath(path)))
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
    return path


# ---------------------------------------------------------------- plan JSON back in

def plain(obj):
    """A report made JSON-ready: numpy arrays and scalars to Python, inf and NaN to None."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        return plain(obj.item())
    return obj


def write_report(path, report):
    """The plan JSON (``--out``)."""
    with open(path, "w") as f:
        json.dump(plain(report), f, indent=1)


def read_json(path, what):
    """Parse a JSON file; ValueError with one line saying what is wrong (``what`` names the file's
    role in the message, e.g. "plan")."""
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        raise ValueError(f"{what} file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {what} {path}: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"cannot read {what} {path}: not valid JSON: "
                         f"{str(exc).splitlines()[0]}") from None


def load_plan(path):
    """Read and check a plan JSON (``--out``). Returns the report dict with what scene building
    needs; raises ValueError with a one-line message naming the problem."""
    data = read_json(path, "plan")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a Parisian camera plan (format must be {FORMAT!r})")
    if data.get("version") not in SUPPORTED_VERSIONS:
        raise ValueError(f"{path}: plan version {data.get('version')!r} is not supported "
                         f"(supported: {', '.join(map(str, SUPPORTED_VERSIONS))})")
    for key, kind in (("settings", dict), ("object", dict), ("cameras", list)):
        if not isinstance(data.get(key), kind):
            raise ValueError(f"{path}: the plan has no {key!r} {kind.__name__}")
    for key in ("lens", "sensor_width", "sensor_height", "sensor_fit", "resolution"):
        if key not in data["settings"]:
            raise ValueError(f"{path}: settings lack {key!r}")
    if not isinstance(data["object"].get("name"), str):
        raise ValueError(f"{path}: object has no name")
    for i, c in enumerate(data["cameras"]):
        if not isinstance(c, dict) or not isinstance(c.get("name"), str):
            raise ValueError(f"{path}: camera {i} has no name")
        try:
            M = np.asarray(c.get("matrix_world"), float)
        except (TypeError, ValueError):
            M = np.zeros(0)
        if M.shape != (4, 4) or not np.all(np.isfinite(M)):
            raise ValueError(f"{path}: camera {i} ({c['name']}) needs matrix_world, 4 rows of 4 numbers")
        if not isinstance(c.get("subnetwork"), int):
            raise ValueError(f"{path}: camera {i} ({c['name']}) needs an integer subnetwork")
    data.setdefault("targets", [])
    return data


# ---------------------------------------------------------------- folder outputs

class StagedFolder:
    """A folder output written into a hidden temporary sibling and moved into place at the end,
    so a failed run leaves no partial file. ``commit`` renames the folder when the target does
    not exist, else moves its files into the existing folder (other files there are kept)."""

    def __init__(self, path):
        self.path = os.path.abspath(path)
        parent = os.path.dirname(self.path)
        if os.path.exists(self.path) and not os.path.isdir(self.path):
            raise ValueError(f"output {path} exists and is not a folder")
        self.tmp = os.path.join(parent, f".partial-{uuid.uuid4().hex[:12]}-{os.path.basename(self.path)}")
        try:
            os.makedirs(self.tmp)
        except OSError as exc:
            raise ValueError(f"cannot write into {path}: {exc.strerror or exc}") from None

    def commit(self):
        if not os.path.exists(self.path):
            os.replace(self.tmp, self.path)
            return
        for name in os.listdir(self.tmp):
            dst = os.path.join(self.path, name)
            if os.path.isdir(dst) and not os.path.islink(dst):
                shutil.rmtree(dst)
            os.replace(os.path.join(self.tmp, name), dst)
        os.rmdir(self.tmp)

    def discard(self):
        shutil.rmtree(self.tmp, ignore_errors=True)
