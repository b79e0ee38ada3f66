"""``metro pick``: find, classify, measure and locate the catalogue's parts in camera images.

Everything is checked before anything is written: the parts file, each verified transform
(the reader refuses tampered, failed and forced files), each image (readable, and of the size
its transform was made for). Then every image is picked and ``picks.json`` (schema
``metro.picks``, version 1, ``docs/picks.md``) is written atomically, with the overlays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

import metro
from metro.errors import InputError

if TYPE_CHECKING:
    from metro.robot.parts import Catalogue
    from metro.robot.vision.locate import Located, Locator, PickOptions

__all__ = [
    "PICKS_SCHEMA",
    "PICKS_VERSION",
    "Camera",
    "Robot",
    "load_camera",
    "load_robot",
    "pick",
    "pick_frame",
]

PICKS_SCHEMA = "metro.picks"
PICKS_VERSION = 1
#: An image may be this much larger than the image region its transform was verified on
#: (the verified points do not reach the image's corners) before it is called the wrong camera.
IMAGE_MARGIN = 0.05


@dataclass(frozen=True, eq=False)
class Camera:
    """One camera of the cell: its verified transform, the file it came from, its view."""

    transform: object  # metro.robot.transform.VerifiedTransform
    view: object  # metro.robot.vision.view.PlaneView
    path: Path
    sha256: str


def load_camera(path: str | Path, allow_forced: bool = False) -> Camera:
    """Load a verified transform (refusing tampered, failed or forced files) and its view."""
    from metro.io.output import sha256_file
    from metro.robot.transform import load_verified_transform
    from metro.robot.vision.view import PlaneView

    path = Path(path)
    vt = load_verified_transform(path, allow_forced=allow_forced)
    return Camera(vt, PlaneView.from_transform(vt), path, sha256_file(path))


@dataclass(frozen=True, eq=False)
class Robot:
    """The cell's arm and its verified robot-to-world transform, with the files they came from."""

    base: object  # metro.io.robot_base.RobotBase
    arm: object  # metro.robot.kinematics.Arm
    arm_spec: str  # the name or file given
    arm_sha256: str | None  # of the arm file (None: one metro ships)
    sha256: str  # of the robot-base file's bytes

    def describe(self) -> dict:
        arm = self.arm
        return {
            "file": self.base.path,
            "sha256": self.sha256,
            "content_sha256": self.base.document["sha256"],
            "verdict": self.base.verdict,
            "arm": {
                "name": arm.name,
                "given": self.arm_spec,
                "sha256": self.arm_sha256,
                "solver": arm.solver,
                "tcp_in_flange": arm.T_flange_tcp.as_matrix().tolist(),
            },
        }


def load_robot(base_path: str | Path, arm: str | Path) -> Robot:
    """Load a robot-base file (refusing tampered, failed files) and the arm (a name or a file).

    The base file's recorded arm, when it has one, must be the same arm (by name): a transform
    measured with one robot says nothing of another's base. Its TCP may differ (a probe for the
    calibration, the gripper for picks).
    """
    from metro.io.output import sha256_file
    from metro.io.robot_base import load_robot_base
    from metro.robot.kinematics import builtin_arms, load_arm

    base_path = Path(base_path)
    base = load_robot_base(base_path)
    the_arm = load_arm(arm)
    recorded = (base.document.get("arm") or {}).get("name")
    if recorded is not None and recorded != the_arm.name:
        raise InputError(
            f"calibrated with the arm {recorded!r}, but the arm given is {the_arm.name!r}: "
            "the robot-to-world transform is of another robot",
            path=base_path,
        )
    arm_sha = None if str(arm) in builtin_arms() else sha256_file(Path(arm))
    return Robot(base, the_arm, str(arm), arm_sha, sha256_file(base_path))


def check_image_size(image: np.ndarray, camera: Camera, image_path: Path) -> None:
    """Refuse an image that is not of the size the camera's transform was made for.

    A transform that records its image size (a DLT camera) must match it exactly; a plane
    transform only tells where its verified points were seen, and the image must contain that
    region (within ``IMAGE_MARGIN``): a smaller image (another camera, a lower resolution) is
    refused, a larger one cannot be told from the right one.
    """
    from metro.robot.transform import _sample_inputs_px

    h, w = image.shape[:2]
    size = camera.view.image_size
    if size is not None:
        if (w, h) != tuple(size):
            raise InputError(
                f"image is {w}x{h} px but the transform {camera.path} is for {size[0]}x{size[1]} "
                "px images: not this camera's image",
                path=image_path,
            )
        return
    region = camera.transform.document.get("validity_region") or {}
    hull = region.get("hull") or []
    if not hull:
        return
    try:
        px = _sample_inputs_px(camera.transform.model, np.asarray(hull, dtype=np.float64))
    except Exception:  # a model with no way back to the image: nothing to compare
        return
    if px is None or not np.isfinite(px).all():
        return
    lo, hi = px.min(axis=0), px.max(axis=0)
    outside = (lo < -IMAGE_MARGIN * np.array([w, h])) | (hi > (1 + IMAGE_MARGIN) * np.array([w, h]))
    if outside.any():
        raise InputError(
            f"image is {w}x{h} px but the transform {camera.path} was verified on image points "
            f"from ({lo[0]:.0f}, {lo[1]:.0f}) to ({hi[0]:.0f}, {hi[1]:.0f}) px: not this "
            "camera's image (or not at its resolution)",
            path=image_path,
        )


def _check_8_bit(image: np.ndarray, path: Path) -> None:
    if image.dtype != np.uint8:
        depth = image.dtype.itemsize * 8
        raise InputError(f"a {depth}-bit image: only 8-bit images are picked", path=path)


def read_colour_image(path: Path, image: np.ndarray, image_path: Path) -> np.ndarray:
    """Read and check a colour frame (``--colour``) for the back-lit ``image``: (h, w, 3) uint8.

    Refused (an :class:`InputError` naming ``path``): what :func:`metro.io.images.read_image`
    refuses; the very same bytes as the image (no second exposure); not 8-bit; grey (a grey
    file is read as three equal channels: no colour to read); not of the image's size (another
    camera).
    """
    from metro.io.images import read_image
    from metro.io.output import sha256_file

    colour = read_image(path, colour=True)  # missing, not an image, truncated, corrupt
    if sha256_file(path) == sha256_file(image_path):
        raise InputError(
            f"the same image as {image_path}: --colour is a second exposure of the same scene, "
            "front-lit (without it the colour is read from the image itself)",
            path=path,
        )
    _check_8_bit(colour, path)
    h, w = image.shape[:2]
    if colour.shape[:2] != (h, w):
        raise InputError(
            f"colour image is {colour.shape[1]}x{colour.shape[0]} px but its image {image_path} "
            f"is {w}x{h} px: not the same camera's frame",
            path=path,
        )
    if not (np.any(colour[..., 0] != colour[..., 1]) or np.any(colour[..., 1] != colour[..., 2])):
        raise InputError(
            "a grey image (its three channels are equal): a colour image needs its colour",
            path=path,
        )
    return colour


def _num(value, digits: int = 4):
    return None if value is None else round(float(value), digits)


def part_rows(located: Sequence[Located], camera: Camera, catalogue: Catalogue) -> list[dict]:
    """The ``parts`` list of one image in picks.json (see docs/picks.md)."""
    view = camera.view
    vt = camera.transform
    rows = []
    if not located:
        return rows
    centres = np.array([[p.x_mm, p.y_mm] for p in located])
    region = vt.document["validity_region"]
    box_lo, box_hi = (
        np.asarray(region["bounding_box"][k], dtype=float)[:2] for k in ("min", "max")
    )
    if len(region["bounding_box"]["min"]) == 3:
        # a camera verified in 3-D (DLT): is the part's 3-D centre (its catalogue height; the
        # footprint for an unknown blob) inside the verified volume
        from metro.robot.vision.stereo import centre_3d_height

        z = [0.0 if p.part is None else centre_3d_height(p.part, 1.0) for p in located]
        inside = vt.inside_validity_region(np.column_stack([centres, z]))
    else:
        inside = vt.inside_validity_region(centres)
    field = ((box_lo + box_hi) / 2, float(np.linalg.norm(box_hi - box_lo)))
    order = np.lexsort((centres[:, 0], centres[:, 1]))  # rows then columns: stable ids
    for n, k in enumerate(order, start=1):
        p = located[k]
        known = p.cls != "unknown"
        reason = p.reason
        pickable = known and bool(inside[k])
        if known and not inside[k]:
            reason = "outside the transform's verified region"
        row = {
            "id": f"p{n}",
            "class": p.cls,
            "kind": p.kind,
            "colour": p.colour,
            "x_mm": _num(p.x_mm),
            "y_mm": _num(p.y_mm),
            "z_mm": None,
            "yaw_deg": _num(p.yaw_deg, 3),
            "size_mm": {key: _num(v) for key, v in p.size_mm.items()},
            "deviation_pct": {key: _num(v, 3) for key, v in p.deviation_pct.items()},
            "px": [_num(p.px[0], 2), _num(p.px[1], 2)],
            "inside_validity_region": bool(inside[k]),
            "pickable": pickable,
            "reason": reason,
            "fit_sigma": _num(p.score, 2),
        }
        if known:
            if view.has_camera:
                row["height_correction"] = "camera model"
            else:
                row["height_correction"] = "none (2-D transform)"
                row["parallax_bound_mm"] = _num(
                    view.parallax_bound_mm(np.array([p.x_mm, p.y_mm]), p.height_mm, field), 3
                )
        if p.holes:
            row["holes"] = [
                {
                    **{
                        key: (_num(v) if isinstance(v, float) else v)
                        for key, v in h.items()
                        if key not in ("size_mm", "deviation_pct")
                    },
                    "size_mm": {key: _num(v) for key, v in h["size_mm"].items()},
                    "deviation_pct": {key: _num(v, 3) for key, v in h["deviation_pct"].items()},
                }
                for h in p.holes
            ]
        if p.first_point_mm is not None:
            row["first_point_mm"] = [_num(p.first_point_mm[0]), _num(p.first_point_mm[1])]
            row["yaw_scan_deg"] = _num(p.yaw_scan_deg, 3)
        rows.append(row)
    located_sorted = [located[k] for k in order]
    located[:] = located_sorted
    return rows


def parts_3d(per_view: Sequence[tuple[Locator, list[Located], list[dict]]]) -> list[dict]:
    """Two cameras: the parts both saw, with their measured height and 3-D centre.

    Also fills ``z_mm`` in both images' rows of each matched part.
    """
    from metro.robot.vision.stereo import match_views

    (loc_a, located_a, rows_a), (loc_b, located_b, rows_b) = per_view
    out = []
    for n, m in enumerate(match_views(located_a, located_b, loc_a, loc_b), start=1):
        ra, rb = rows_a[m.index_a], rows_b[m.index_b]
        z = _num(m.xyz_mm[2])
        ra["z_mm"] = rb["z_mm"] = z
        out.append(
            {
                "id": f"s{n}",
                "class": ra["class"],
                "views": [ra["id"], rb["id"]],
                "x_mm": _num(m.xyz_mm[0]),
                "y_mm": _num(m.xyz_mm[1]),
                "z_mm": z,
                "height_scale": _num(m.height_scale, 5) if m.height_measured else None,
                "height_scale_sigma": (
                    _num(m.height_scale_sigma, 5) if math.isfinite(m.height_scale_sigma) else None
                ),
                "disagreement_mm": _num(m.disagreement_mm),
                "pickable": bool(ra["pickable"] and rb["pickable"]),
            }
        )
        if not m.height_measured:
            out[-1]["note"] = (
                "height not measured: the two views see it shifted alike (too small a "
                "baseline); z_mm is the catalogue's"
            )
    return out


def pick_frame(
    image: np.ndarray, locator: Locator, colour_image: np.ndarray | None = None
) -> tuple[list[Located], str]:
    """The per-frame core: segment, measure, classify, locate (no I/O); the solids' colours
    from ``colour_image`` when given (a front-lit exposure of the same unmoved scene)."""
    from metro.robot.vision.locate import locate_parts

    return locate_parts(image, locator, colour_image)


def pick(
    image_paths: Sequence[str | Path],
    transform_paths: Sequence[str | Path],
    output: str | Path,
    parts_path: str | Path | None = None,
    lighting: str = "auto",
    overlay_dir: str | Path | None = None,
    options: PickOptions | None = None,
    force: bool = False,
    argv: Sequence[str] | None = None,
    robot_path: str | Path | None = None,
    arm: str | Path | None = None,
    bins_path: str | Path | None = None,
    home_deg: ArrayLike | None = None,
    urscript_path: str | Path | None = None,
    colour_paths: Sequence[str | Path] | None = None,
) -> dict:
    """Pick every image with its camera's transform; write picks.json (and overlays).

    Parameters
    ----------
    image_paths : list of path
        One image per transform, in the order of ``transform_paths``.
    transform_paths : list of path
        Verified-transform files (``metro export``), one per camera.
    output : path
        picks.json to write (refused if it exists, unless ``force``).
    parts_path : path, optional
        A parts catalogue (TOML); default: metro's own.
    lighting : str
        ``auto``, ``back`` or ``front``.
    overlay_dir : path, optional
        A folder for one PNG per image with what was found drawn on it.
    options : metro.robot.vision.locate.PickOptions, optional
    robot_path : path, optional
        A robot-base file (``metro calibrate robot``): plan every part for the arm (grasp,
        joints, its bin or hole; ``docs/picks.md``). Needs ``arm``. With two cameras the
        parts both saw (``parts_3d``) are planned, at the mean of the views' centres.
    arm : str or path, optional
        The arm: a name metro ships (``ur5e``) or an arm file; its TCP is the gripper's.
    bins_path : path, optional
        A bins file (``metro.robot.placements``); default its ``DEFAULT_BINS``.
    home_deg : array_like, optional
        The joints the arm starts from, deg (default 0).
    urscript_path : path, optional
        Also write the plans as a URScript program (needs ``robot_path``).
    colour_paths : list of path, optional
        One colour image per image, in the same order: a second exposure of the same unmoved
        scene by the same camera, front-lit; the geometry is the image's (back light: the
        silhouette), the solids' colours are read from it (:func:`read_colour_image`).

    Returns
    -------
    dict
        The picks document as written.
    """
    import sys

    import cv2

    from metro.io.images import read_image
    from metro.io.output import check_writable, sha256_file, write_bytes_atomic, write_json_atomic
    from metro.robot.parts import default_parts, load_parts
    from metro.robot.vision.locate import Locator, PickOptions
    from metro.robot.vision.overlay import draw_overlay
    from metro.robot.vision.segment import SegmentOptions

    image_paths = [Path(p) for p in image_paths]
    transform_paths = [Path(p) for p in transform_paths]
    if not transform_paths:
        raise InputError("give the camera's verified transform (--transform T.json)")
    if len(image_paths) != len(transform_paths):
        raise InputError(
            f"{len(image_paths)} image(s) for {len(transform_paths)} transform(s): give one image "
            "per --transform, in the same order"
        )
    colour_paths = None if colour_paths is None else [Path(p) for p in colour_paths]
    if colour_paths is not None and len(colour_paths) != len(image_paths):
        raise InputError(
            f"{len(colour_paths)} colour image(s) for {len(image_paths)} image(s): give one "
            "--colour per --transform, in the same order"
        )
    output = Path(output)
    check_writable(output, force)
    overlay_paths = []
    if overlay_dir is not None:
        overlay_dir = Path(overlay_dir)
        if overlay_dir.exists() and not overlay_dir.is_dir():
            raise InputError("exists and is not a folder", path=overlay_dir)
        overlay_paths = [overlay_dir / f"{p.stem}.overlay.png" for p in image_paths]
        if len(set(overlay_paths)) != len(overlay_paths):
            raise InputError("two images have the same name: their overlays would collide")
        for p in overlay_paths:
            check_writable(p, force)
    catalogue = default_parts() if parts_path is None else load_parts(parts_path)
    cameras = [load_camera(p) for p in transform_paths]
    robot, bins, home = _robot_inputs(
        robot_path, arm, bins_path, home_deg, urscript_path, catalogue, force
    )
    images = []
    for path, camera in zip(image_paths, cameras, strict=True):
        image = read_image(path, colour=True)
        _check_8_bit(image, path)
        check_image_size(image, camera, path)
        images.append(image)
    colours = [None] * len(images)
    if colour_paths is not None:
        colours = [
            read_colour_image(c, image, path)
            for c, image, path in zip(colour_paths, images, image_paths, strict=True)
        ]
    if options is None:
        options = PickOptions(segment=SegmentOptions(lighting=lighting))
    doc_images = []
    drawn = []
    per_view = []
    for path, image, colour, camera, index in zip(
        image_paths, images, colours, cameras, range(len(images)), strict=True
    ):
        locator = Locator(camera.view, catalogue, options)
        located, used = pick_frame(image, locator, colour)
        rows = part_rows(located, camera, catalogue)
        per_view.append((locator, located, rows))
        h, w = image.shape[:2]
        entry = {
            "file": str(path),
            "sha256": sha256_file(path),
            "size_px": [w, h],
            "transform": index,
            "lighting": used,
        }
        if colour is not None:
            c = colour_paths[index]
            entry["colour_image"] = {"file": str(c), "sha256": sha256_file(c)}
        doc_images.append({**entry, "parts": rows})
        if overlay_paths:
            drawn.append(draw_overlay(image, rows, located, camera.view))
    doc = {
        "schema": PICKS_SCHEMA,
        "version": PICKS_VERSION,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "metro_version": metro.__version__,
        "command_line": list(sys.argv if argv is None else argv),
        "transforms": [
            {
                "file": str(c.path),
                "sha256": c.sha256,
                "content_sha256": c.transform.document["sha256"],
                "verdict": c.transform.verdict,
                "model": c.view.model_spec,
                "height_correction": "camera model"
                if c.view.has_camera
                else "none (2-D transform)",
            }
            for c in cameras
        ],
        "parts_file": {
            "file": None if parts_path is None else str(parts_path),
            "sha256": catalogue.sha256,
            "default": parts_path is None,
        },
        "options": {
            "lighting": options.segment.lighting,
            "threshold": options.segment.method,
            "closing": options.segment.closing,
            "min_area_mm2": options.min_area_mm2,
            "height_correction": options.height_correction,
        },
        "images": doc_images,
    }
    if len(per_view) == 2:
        doc["parts_3d"] = parts_3d(per_view)
    program = None
    if robot is not None:
        program = _plan_robot(doc, robot, catalogue, bins, bins_path, home, urscript_path)
    if overlay_paths:
        overlay_dir.mkdir(parents=True, exist_ok=True)
        for p, canvas in zip(overlay_paths, drawn, strict=True):
            ok, png = cv2.imencode(".png", canvas)
            write_bytes_atomic(p, png.tobytes(), force=force)
    if program is not None:
        write_bytes_atomic(urscript_path, program.encode("ascii"), force=force)
    write_json_atomic(output, doc, force=force)
    return doc


def _robot_inputs(robot_path, arm, bins_path, home_deg, urscript_path, catalogue, force):
    """Check and load what ``--robot`` needs, before any work: (robot, bins, home joints)."""
    from metro.io.output import check_writable
    from metro.robot.placements import DEFAULT_BINS, load_bins

    if robot_path is None:
        if any(v is not None for v in (arm, bins_path, urscript_path, home_deg)):
            raise InputError(
                "--arm, --bins, --home-deg and --urscript plan for a robot: give --robot too"
            )
        return None, None, None
    if arm is None:
        raise InputError("--robot needs the arm: --arm ur5e (a name metro ships) or an arm file")
    if urscript_path is not None:
        check_writable(Path(urscript_path), force)
    robot = load_robot(robot_path, arm)
    bins = DEFAULT_BINS if bins_path is None else load_bins(bins_path, catalogue)
    n = robot.arm.n_joints
    home = np.zeros(n) if home_deg is None else np.radians(np.asarray(home_deg, dtype=float))
    if home.shape != (n,) or not np.isfinite(home).all():
        raise InputError(f"--home-deg needs {n} finite joint values for {robot.arm.name}")
    return robot, bins, home


def _plan_rows(doc) -> tuple[list[dict], list[dict]]:
    """(the dicts the plans go into, the rows to plan): one camera's rows, or two cameras'
    ``parts_3d`` as rows (the first view's row at the mean of the two views' centres)."""
    if "parts_3d" not in doc:
        rows = doc["images"][0]["parts"]
        return rows, rows
    first = {r["id"]: r for r in doc["images"][0]["parts"]}
    second = {r["id"]: r for r in doc["images"][1]["parts"]}
    rows = []
    for s in doc["parts_3d"]:
        a, b = first[s["views"][0]], second[s["views"][1]]
        reason = a["reason"] if not a["pickable"] else (b["reason"] if not b["pickable"] else None)
        # each view's footprint centre is height-corrected by its own camera model; their mean
        # is the grasp's (the triangulated centre's x, y are worse when the cameras are close)
        x, y = (a["x_mm"] + b["x_mm"]) / 2, (a["y_mm"] + b["y_mm"]) / 2
        rows.append(
            {**a, "id": s["id"], "x_mm": x, "y_mm": y, "pickable": s["pickable"], "reason": reason}
        )
    return doc["parts_3d"], rows


def _robot_notes(arm, T_base_world, home) -> list[str]:
    """What the user should know about the arm the plans were made for."""
    from metro.robot.plans import above_the_plane

    notes = []
    if np.allclose(arm.T_flange_tcp.as_matrix(), np.eye(4)):
        notes.append(
            f"the arm's TCP is {arm.name}'s bare flange: the plans put the flange at the grasp "
            "point; give an arm file whose [tool] is the gripper's grasp point"
        )
    why = above_the_plane(arm, T_base_world)(home)
    if why:
        notes.append(f"at the start joints (--home-deg) {why}: the first move starts there")
    return notes


def _plan_robot(doc, robot, catalogue, bins, bins_path, home, urscript_path) -> str | None:
    """Plan every part for the arm; fill the rows and ``doc['robot']``.

    One camera: the image's rows are planned and filled. Two: the parts both cameras saw
    (``parts_3d``: at the mean of the two views' footprint centres, with the first view's
    class, yaw and holes) are planned and their ``parts_3d`` entries filled; a part one camera
    alone saw is not (the image rows keep what the camera said). Returns the URScript
    program's text when ``urscript_path`` is given. Refuses (an :class:`InputError` naming
    the robot-base file) a scene where parts were planned and the arm reaches none of them:
    the base file is not this cell's, or the arm is not.
    """
    from metro.robot.plans import APPROACH_MM, RETREAT_MM, plan_cell
    from metro.robot.urscript import urscript_program

    targets, rows = _plan_rows(doc)
    plans = plan_cell(rows, catalogue, robot.arm, robot.base.T_base_world, bins, home)
    for target, plan in zip(targets, plans, strict=True):
        target.update(plan.row_fields())
    tried = [p for p in plans if p.grasp is not None]
    if tried and not any(p.pickable for p in plans):
        raise InputError(
            f"the arm {robot.arm.name} can pick none of the {len(tried)} part(s) planned "
            f"(first: {tried[0].reason}): is this robot-base file this cell's, and the arm its?",
            path=robot.base.path,
        )
    doc["robot"] = {
        **robot.describe(),
        "home_rad": np.asarray(home, dtype=float).tolist(),
        "approach_mm": APPROACH_MM,
        "retreat_mm": RETREAT_MM,
        "bins_file": None if bins_path is None else str(bins_path),
        "bins": [b.to_dict() for b in bins],
        "program": None if urscript_path is None else str(urscript_path),
        "notes": _robot_notes(robot.arm, robot.base.T_base_world, home),
    }
    doc["placements"] = [
        {
            "id": p.part_id,
            "class": p.part_class,
            **(dict(p.target) if p.pickable else {"to": None}),
            "reason": p.reason if not p.pickable else p.note,
        }
        for p in plans
        if p.part_class != "unknown"
    ]
    if urscript_path is None:
        return None
    header = (
        f"metro {metro.__version__}: the picks of {', '.join(i['file'] for i in doc['images'])}",
        f"arm {robot.arm.name}; robot base {robot.base.path} (sha256 {robot.sha256})",
        f"created {doc['created_utc']}; poses in the base frame: m and rotation vectors (rad)",
    )
    return urscript_program(plans, robot.arm, home, header=header)


def yaw_error_deg(measured: float | None, truth: float, symmetry: int) -> float | None:
    """Signed yaw error (deg) modulo the symmetry (360 / n); None when there is no yaw."""
    if measured is None or symmetry == 0:
        return None
    period = 360.0 / symmetry
    return (measured - truth + period / 2) % period - period / 2
