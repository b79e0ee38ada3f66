"""``metro pick``'s per-frame core against the bare OpenCV pipeline it builds on, in one run.

The frame: 1920x1080, 30 catalogue parts, back light (``metro.sim.parts_scene``), seen by the demo
cell's camera; the transform: the demo cell's certified ``camera`` model. The core is
:func:`metro.robot.vision.locate.locate_parts` (grey, threshold, closing, contours with holes,
outlines to the plane, features, classification, height-corrected pose, sizes) with its
:class:`Locator` built once (as a cell running all day does). The baseline is what every blob
analysis starts with: grey, Otsu's threshold, a closing (3x3, three times, as the dissertation)
and ``cv2.connectedComponentsWithStats``. They are timed in pairs, one right after the other
(``REPEAT`` pairs, so the other engineers' load on these 2 cores falls on both alike): the
median and the range of each, and of the pairs' ratios, are printed with the frames per
second; then the same with OpenCV on one thread, in CPU time (the work itself, not the
machine's load). Both sides run in this one process with the same OpenCV thread count; the
core's per-blob work (features, fits, sizes) is Python on one thread either way. Last, what a
cell would run on two cores: two frames in flight, two worker processes (forked, OpenCV on one
thread each) each running ``THROUGHPUT_FRAMES`` frames, started together; the frames per second
of the pair, wall clock, for each side in turn (``THROUGHPUT_ROUNDS`` rounds, alternated), and
the workers' CPU time a frame, which gives the frames per second two free cores would. The
machine's load is printed before and after (the other engineers share these cores).
"""

from __future__ import annotations

import multiprocessing
import time

import cv2
import numpy as np

from metro.robot.parts import default_parts
from metro.robot.vision.locate import Locator, PickOptions, locate_parts
from metro.robot.vision.segment import SegmentOptions

N_PARTS = 30
REPEAT = 20
THROUGHPUT_FRAMES = 20
THROUGHPUT_ROUNDS = 3
WORKERS = 2
KERNEL = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))


def bare_pipeline(image: np.ndarray):
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    _, mask = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY_INV | cv2.THRESH_OTSU)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, KERNEL, iterations=3)
    return cv2.connectedComponentsWithStats(mask)


def main() -> None:
    from bench.pick_study import demo_transform
    from bench.timing import load
    from metro.robot.vision.view import PlaneView
    from metro.sim.parts_scene import demo_camera, render_parts_scene

    catalogue = default_parts()
    metal = [p.name for p in catalogue.parts if p.kind in ("bolt", "nut", "washer")]
    names = [metal[k % len(metal)] for k in range(N_PARTS)]
    scene = render_parts_scene(
        catalogue, names, demo_camera(), np.random.default_rng(7), "back", clearance_px=6
    )
    view = PlaneView.from_transform(demo_transform())
    locator = Locator(view, catalogue, PickOptions(segment=SegmentOptions(lighting="back")))
    located, _ = locate_parts(scene.image, locator)  # builds the lookup table once
    n_blobs = bare_pipeline(scene.image)[0] - 1
    threads = cv2.getNumThreads()
    recognised = sum(p.cls != "unknown" for p in located)
    print(
        f"1920x1080 frame, {len(scene.truth)} parts ({recognised} recognised, {n_blobs} blobs), "
        f"{REPEAT} pairs; {load()}"
    )
    for label, clock, n_threads in (
        (f"wall clock, OpenCV threads {threads}", time.perf_counter, threads),
        ("CPU time, OpenCV threads 1", time.process_time, 1),
    ):
        cv2.setNumThreads(n_threads)
        core, bare = [], []
        for _ in range(REPEAT):
            for fn, into in ((lambda: locate_parts(scene.image, locator), core),
                             (lambda: bare_pipeline(scene.image), bare)):  # fmt: skip
                t0 = clock()
                fn()
                into.append(clock() - t0)
        core, bare = np.array(core), np.array(bare)
        ratio = core / bare
        print(f"{label}:")
        print(f"  bare OpenCV (grey + Otsu + close 3x + connected components): {_spread(bare)}")
        print(f"  metro pick core (locate_parts):                              {_spread(core)}")
        print(
            f"  ratio core / bare: median {np.median(ratio):.2f} (range {ratio.min():.2f} .. "
            f"{ratio.max():.2f}; target <= 1.5); core {1 / np.median(core):.1f} frames/s "
            "(target >= 60)"
        )
    cv2.setNumThreads(threads)
    print(
        f"two frames in flight: {WORKERS} worker processes, OpenCV threads 1 each, "
        f"{THROUGHPUT_FRAMES} frames each, {THROUGHPUT_ROUNDS} rounds:"
    )
    sides = {
        "core": lambda: locate_parts(scene.image, locator),
        "bare": lambda: bare_pipeline(scene.image),
    }
    rates = {name: [] for name in sides}
    cpus = {name: [] for name in sides}
    for _ in range(THROUGHPUT_ROUNDS):
        for name, fn in sides.items():
            rate, cpu = _throughput(fn)
            rates[name].append(rate)
            cpus[name].append(cpu)
    for name, label in (("bare", "bare OpenCV"), ("core", "metro pick core")):
        r, c = np.array(rates[name]), np.array(cpus[name]) * 1e3
        print(f"  {label + ':':16s} median {np.median(r):6.1f} frames/s (range {r.min():.1f} .. "
              f"{r.max():.1f}); a worker's CPU time {np.median(c):.2f} ms a frame, so "
              f"{WORKERS * 1e3 / np.median(c):.1f} frames/s on {WORKERS} free cores")  # fmt: skip
    ratio = np.array(rates["bare"]) / np.array(rates["core"])
    free = WORKERS / np.median(cpus["core"])
    print(
        f"  ratio core / bare (time a frame): median {np.median(ratio):.2f} (range "
        f"{ratio.min():.2f} .. {ratio.max():.2f}); core {np.median(rates['core']):.1f} frames/s "
        f"on these 2 cores, {free:.1f} on 2 free ones (target >= 60)"
    )
    print(f"after: {load()}")


def _throughput(fn) -> tuple[float, float]:
    """Frames per second of ``WORKERS`` forked processes each running ``fn`` (one frame)
    ``THROUGHPUT_FRAMES`` times, wall clock from their common start to the last one's end, and
    the workers' CPU time a frame (s: what a frame costs a core, whatever the others' load)."""
    ctx = multiprocessing.get_context("fork")
    start = ctx.Barrier(WORKERS + 1)
    cpu = ctx.Queue()
    workers = [ctx.Process(target=_work, args=(fn, start, cpu)) for _ in range(WORKERS)]
    for w in workers:
        w.start()
    start.wait()
    t0 = time.perf_counter()
    seconds = [cpu.get() for _ in workers]
    for w in workers:
        w.join()
    wall = time.perf_counter() - t0
    if any(w.exitcode for w in workers):
        raise RuntimeError("a throughput worker failed")
    return WORKERS * THROUGHPUT_FRAMES / wall, sum(seconds) / (WORKERS * THROUGHPUT_FRAMES)


def _work(fn, start, cpu) -> None:
    cv2.setNumThreads(1)
    fn()  # warm (the forked copy's caches)
    start.wait()
    t0 = time.process_time()
    for _ in range(THROUGHPUT_FRAMES):
        fn()
    cpu.put(time.process_time() - t0)


def _spread(seconds: np.ndarray) -> str:
    ms = seconds * 1e3
    return f"median {np.median(ms):7.2f} ms (range {ms.min():.2f} .. {ms.max():.2f})"


if __name__ == "__main__":
    main()
