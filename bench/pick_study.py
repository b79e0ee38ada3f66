"""The pick runtime's acceptance study (issue 11): metro pick on simulated scenes, per lighting.

``python -m bench.pick_study [--scenes N] [--parts N] [--seed S]`` renders ``N`` scenes of
random catalogue parts for each of the five lightings (``metro.sim.parts_scene``: back light and
four front lights) with seeds from ``S`` on (not the seeds the code was tuned on: those were
100..110), picks them with the demo cell's certified transform (the ``camera`` model, fitted and
verified on the demo cell's points exactly as ``metro demo`` does), and prints one table:
class accuracy (right / wrong / unknown), the bolts' head side, centre error (RMS, max), yaw
error, sizes, per lighting; then the height-correction twin (the back-lit scenes picked with the
correction off: the error of the parts at the plate's edge).

The back light's scenes are rendered with a second exposure of the same unmoved placement under
the dome (``render_lit_scenes``: the back-lit image is the very one ``render_parts_scene`` gives
for the seed) and picked twice: ``back`` alone, and ``back+colour`` (the geometry back-lit, the
solids' colours from the dome's frame, as ``metro pick --colour``); its twin picks each back-lit
frame with the colour frame of the *next* scene (another placement): no wrong class allowed.

Rendering dominates the run time (front light casts shadow rays): about 10 s a scene back-lit and
30-60 s front-lit on this machine. It is a study, not a benchmark: ``python -m bench`` does not
run it.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import defaultdict

import numpy as np

from metro.robot.parts import default_parts
from metro.robot.vision.locate import Locator, PickOptions, locate_parts
from metro.robot.vision.segment import SegmentOptions
from metro.robot.vision.silhouette import symmetry_of
from metro.workflows.pick import yaw_error_deg

EDGE_MM = 150.0  # "at the plate's edge": this far or more from the point under the camera


def demo_transform():
    """The demo cell's certified ``camera`` transform (in memory, as metro demo exports it)."""
    import tempfile
    from pathlib import Path

    from metro.io.output import write_json_atomic
    from metro.points import PointSet
    from metro.robot.transform import export_transform, load_verified_transform
    from metro.sim.plane_cell import PlaneCellSpec, simulate_plane_cell
    from metro.solvers.camera_plane import CameraPlaneModel
    from metro.workflows.calibration import verify_plane
    from metro.workflows.demo import DEMO_SEED

    cell = simulate_plane_cell(PlaneCellSpec(), np.random.default_rng(DEMO_SEED))
    ctl, chk = cell.control, cell.check
    model = CameraPlaneModel.fit(
        ctl.image_px, ctl.world_cmm_mm[:, :2], cell.camera.camera_matrix, cell.camera.distortion
    )
    image = PointSet(chk.ids, chk.image_px)
    reference = PointSet(chk.ids, chk.world_cmm_mm, roles=("check",) * len(chk.ids))
    verification, _ = verify_plane(model, image, reference, tolerance_mm=0.1)
    doc = export_transform(model.to_dict(), verification.to_dict())
    with tempfile.TemporaryDirectory() as folder:
        return load_verified_transform(write_json_atomic(Path(folder) / "t.json", doc))


def match(located, truth, within_mm: float = 5.0):
    """Each true part with the pick nearest its centre (None when none is within ``within_mm``)."""
    out = []
    for t in truth:
        best, dist = None, within_mm
        for p in located:
            d = math.hypot(p.x_mm - t.centre_mm[0], p.y_mm - t.centre_mm[1])
            if d < dist:
                best, dist = p, d
        out.append((t, best, dist if best is not None else None))
    return out


def yaw_error(p, t, catalogue) -> float | None:
    if t.yaw_deg is None:
        return None
    return yaw_error_deg(p.yaw_deg, t.yaw_deg, symmetry_of(catalogue.by_name[t.name]))


class Tally:
    """Per lighting: counts and errors."""

    def __init__(self):
        self.n = 0
        self.right = self.wrong = self.unknown = self.missed = 0
        self.by_kind = defaultdict(lambda: [0, 0])  # kind -> [right, total]
        self.centre = []
        self.yaw = []
        self.head = [0, 0]
        self.sizes = []
        self.wrong_examples = []

    def add(self, matched, catalogue):
        for t, p, d in matched:
            self.n += 1
            kind = t.kind if t.kind != "solid" else "solid"
            self.by_kind[kind][1] += 1
            if p is None:
                self.missed += 1
                continue
            if p.cls == "unknown":
                self.unknown += 1
                continue
            if p.cls != t.name:
                self.wrong += 1
                self.wrong_examples.append((t.name, p.cls))
                continue
            self.right += 1
            self.by_kind[kind][0] += 1
            self.centre.append(d)
            e = yaw_error(p, t, catalogue)
            if e is not None:
                self.yaw.append(abs(e))
            if t.kind == "bolt" and e is not None:
                self.head[1] += 1
                self.head[0] += abs(e) < 90
            self.sizes.extend(abs(v) for v in p.deviation_pct.values())


#: The front light whose frame gives the back-lit scenes' colours (the ``back+colour`` row).
COLOUR_LIGHTING = "diffuse"


def run_scenes(lighting, seeds, n_parts, catalogue, camera, view, twin=False):
    """Render and pick; with ``twin`` also pick with the height correction off. Under back
    light each scene is also picked with its colour frame, and with the next scene's.

    Returns (tally, edge errors on, edge errors off, render s, pick s, colour tallies: None or
    (with its own colour frame, with the next scene's)).
    """
    from metro.sim.parts_scene import render_lit_scenes, render_parts_scene

    tally = Tally()
    with_colour = (Tally(), Tally()) if lighting == "back" else None
    # front light: the same frames picked with the edge fit off (its before / after)
    unrefined = Tally() if lighting != "back" else None
    no_edges = Locator(
        view, catalogue, PickOptions(segment=SegmentOptions(lighting="auto"), edge_fit=False)
    )
    pairs = []
    edge_on, edge_off = [], []
    render_s = pick_s = 0.0
    locator = Locator(view, catalogue, PickOptions(segment=SegmentOptions(lighting="auto")))
    off = Locator(
        view,
        catalogue,
        PickOptions(segment=SegmentOptions(lighting="auto"), height_correction=False),
    )
    nadir = view.nadir_mm
    for seed in seeds:
        t0 = time.perf_counter()
        if with_colour is not None:  # the back-lit image is render_parts_scene's for the seed
            scene, front = render_lit_scenes(
                catalogue, n_parts, camera, np.random.default_rng(seed), ("back", COLOUR_LIGHTING)
            )
            pairs.append((scene, front))
        else:
            scene = render_parts_scene(
                catalogue, n_parts, camera, np.random.default_rng(seed), lighting
            )
        t1 = time.perf_counter()
        located, _ = locate_parts(scene.image, locator)
        pick_s += time.perf_counter() - t1
        render_s += t1 - t0
        if with_colour is not None:
            coloured, _ = locate_parts(scene.image, locator, front.image)
            with_colour[0].add(match(coloured, scene.truth), catalogue)
        matched = match(located, scene.truth)
        tally.add(matched, catalogue)
        if unrefined is not None:
            unrefined.add(match(locate_parts(scene.image, no_edges)[0], scene.truth), catalogue)
        edge = [(t, p, d) for t, p, d in matched if np.hypot(*(t.centre_mm - nadir)) > EDGE_MM]
        edge_on += [d for t, p, d in edge if p is not None and p.cls == t.name]
        if twin:
            for t, p, d in match(locate_parts(scene.image, off)[0], scene.truth, within_mm=20.0):
                if (
                    p is not None
                    and np.hypot(*(t.centre_mm - nadir)) > EDGE_MM
                    and t.kind != "bolt"
                ):
                    edge_off.append(d)
    if with_colour is not None and len(pairs) > 1:
        for k, (scene, _front) in enumerate(pairs):
            other = pairs[(k + 1) % len(pairs)][1]
            located, _ = locate_parts(scene.image, locator, other.image)
            with_colour[1].add(match(located, scene.truth), catalogue)
    return tally, edge_on, edge_off, render_s, pick_s, with_colour, unrefined


def _rms(values) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else float("nan")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=2, help="scenes per lighting")
    parser.add_argument("--parts", type=int, default=25, help="parts per scene")
    parser.add_argument("--seed", type=int, default=5000, help="first seed")
    parser.add_argument("--lightings", default="back,diffuse,ring,raking,point")
    parser.add_argument(
        "--stereo", metavar="LIGHTING", help="instead: the two-camera study under this lighting"
    )
    args = parser.parse_args(argv)
    if args.stereo:
        stereo_study(args.scenes, args.parts, args.seed, args.stereo)
        return

    from metro.robot.vision.view import PlaneView
    from metro.sim.parts_scene import LIGHTINGS, demo_camera

    catalogue = default_parts()
    view = PlaneView.from_transform(demo_transform())
    camera = demo_camera()
    lightings = args.lightings.split(",")
    unknown = sorted(set(lightings) - set(LIGHTINGS))
    if unknown:
        parser.error(f"--lightings: unknown {', '.join(unknown)} (one of {', '.join(LIGHTINGS)})")
    rows = []
    twin = colour_twin = None
    for lighting in lightings:
        # each lighting's seeds by its place in LIGHTINGS, not in --lightings: a partial run
        # renders the very scenes of the full run's rows
        k = LIGHTINGS.index(lighting)
        seeds = [args.seed + 1000 * k + s for s in range(args.scenes)]
        tally, edge, edge_off, render_s, pick_s, with_colour, unrefined = run_scenes(
            lighting, seeds, args.parts, catalogue, camera, view, twin=lighting == "back"
        )
        rows.append((lighting, tally, edge, render_s, pick_s))
        if unrefined is not None:
            rows.append((f"{lighting}-e", unrefined, None, 0.0, 0.0))
        if lighting == "back":
            twin = (edge, edge_off)
            rows.append(("back+colour", with_colour[0], None, 0.0, 0.0))
            colour_twin = with_colour[1]
        print(f"# {lighting}: rendered in {render_s:.0f} s, picked in {pick_s:.1f} s", flush=True)

    print(
        f"\nmetro pick on simulated scenes: {args.scenes} scene(s) x {args.parts} parts per "
        f"lighting, seeds {args.seed}.., the demo cell's certified camera transform"
    )
    head = (
        f"{'lighting':11s} {'parts':>5s} {'right':>6s} {'wrong':>5s} {'unknown':>7s} "
        f"{'missed':>6s} {'metal':>7s} {'solids':>7s} {'head':>7s} {'rms mm':>7s} "
        f"{'max mm':>7s} {'yaw max':>7s} {'size<0.5%':>9s} {'size max%':>9s}"
    )
    print(head)
    for lighting, t, _, _, _ in rows:
        metal = [t.by_kind[k] for k in ("bolt", "nut", "washer")]
        metal_right, metal_n = sum(m[0] for m in metal), sum(m[1] for m in metal)
        solid_right, solid_n = t.by_kind["solid"]
        within = sum(s <= 0.5 for s in t.sizes) / len(t.sizes) if t.sizes else float("nan")

        def pct(a, b):
            return f"{100 * a / b:6.1f}%" if b else "     -"

        print(
            f"{lighting:11s} {t.n:5d} {pct(t.right, t.n)} {t.wrong:5d} {t.unknown:7d} "
            f"{t.missed:6d} {pct(metal_right, metal_n)} {pct(solid_right, solid_n)} "
            f"{pct(*t.head)} {_rms(t.centre):7.3f} {max(t.centre, default=float('nan')):7.3f} "
            f"{max(t.yaw, default=float('nan')):7.2f} {100 * within:8.1f}% "
            f"{max(t.sizes, default=float('nan')):9.2f}"
        )
    if any(r[0].endswith("-e") for r in rows):
        print("(-e: the same frames picked with the edge fit off, PickOptions(edge_fit=False))")
    for lighting, t, _, _, _ in rows:
        if t.wrong_examples:
            shown = ", ".join(f"{a} as {b}" for a, b in t.wrong_examples[:6])
            print(f"wrong under {lighting}: {shown}")
    if colour_twin is not None and colour_twin.n:
        t = colour_twin
        print(
            f"back+colour twin (each back-lit frame with the next scene's {COLOUR_LIGHTING} "
            f"frame): {t.right} right, {t.wrong} wrong, {t.unknown} unknown of {t.n} parts"
        )
    if twin is not None:
        on, off = twin
        print(
            f"height correction twin (back light, parts > {EDGE_MM:g} mm from the nadir): "
            f"on: RMS {_rms(on):.3f} mm, max {max(on, default=float('nan')):.3f} mm (n = "
            f"{len(on)}); off: RMS {_rms(off):.3f} mm, min {min(off, default=float('nan')):.3f}"
            f" mm (n = {len(off)})"
        )


def stereo_study(n_scenes: int, n_parts: int, seed: int, lighting: str) -> None:
    """Two cameras (the stereo cell's, as their DLT models): 3-D centre error of matched parts."""
    from metro.robot.vision.stereo import match_views
    from metro.robot.vision.view import PlaneView, _dlt_to_plane
    from metro.sim.parts_scene import render_stereo_parts_scene
    from metro.sim.stereo_cell import stereo_cameras, true_dlt_camera

    catalogue = default_parts()
    cameras = stereo_cameras()
    locators = []
    for camera in cameras:
        dlt = true_dlt_camera(camera)
        view = PlaneView(_dlt_to_plane(dlt), dlt.centre_mm, "dlt_camera", tuple(camera.image_size))
        options = PickOptions(segment=SegmentOptions(lighting="auto"))
        locators.append(Locator(view, catalogue, options))
    errors, xy_errors, z_errors, n_truth, n_matched, wrong = [], [], [], 0, 0, 0
    for k in range(n_scenes):
        scenes = render_stereo_parts_scene(
            catalogue, n_parts, list(cameras), np.random.default_rng(seed + k), lighting
        )
        located = [locate_parts(s.image, loc)[0] for s, loc in zip(scenes, locators, strict=True)]
        truth = scenes[0].truth
        n_truth += len(truth)
        for m in match_views(located[0], located[1], *locators):
            pick = located[0][m.index_a]
            d = [np.linalg.norm(m.xyz_mm[:2] - t.centre_mm) for t in truth]
            t = truth[int(np.argmin(d))]
            if t.name != pick.cls:
                wrong += 1
                continue
            n_matched += 1
            e = m.xyz_mm - np.asarray(t.centre_3d_mm)
            errors.append(float(np.linalg.norm(e)))
            xy_errors.append(float(np.linalg.norm(e[:2])))
            z_errors.append(float(abs(e[2])))
    print(
        f"two cameras (the stereo cell's, true DLT models), {lighting} light, {n_scenes} scene(s) "
        f"x "
        f"{n_parts} parts, seeds {seed}..: {n_matched} of {n_truth} parts matched in both views "
        f"({wrong} with the wrong class); 3-D centre error RMS {_rms(errors):.3f} mm, max "
        f"{max(errors, default=float('nan')):.3f} mm (xy RMS {_rms(xy_errors):.3f}, z RMS "
        f"{_rms(z_errors):.3f} mm)"
    )


if __name__ == "__main__":
    main()
