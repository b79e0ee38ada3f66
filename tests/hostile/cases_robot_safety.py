"""Wrong results that would reach the robot (issue 9): degenerate reference geometry, degenerate
models, repeated camera views, hand-edited results and files outside the results folder.

Each row failed on main before its fix (exit 0, or the wrong message). The faults (signals,
concurrent runs, parents of a failed run) need real processes and timing; they are tested in
``tests/test_robot_safety.py``. How to add a row: see ``catalogue.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

from tests.hostile.cases_input import every_row
from tests.hostile.catalogue import Case, combine, data, edit, edit_json

PLANE = "calibrate plane --image-points {image_points} --reference {bad} -o {tmp}/p.json --model"


def _xy(change):
    """Every reference row's x, y replaced by ``change(k, x, y)`` (columns from the header)."""

    def text_change(text: str) -> str:
        header = next(
            line for line in text.splitlines() if line.strip() and not line.startswith("#")
        )
        cols = header.lower().split(",")
        ix, iy = cols.index("x"), cols.index("y")
        count = iter(range(10**6))

        def row(fields):
            k = next(count)
            fields[ix], fields[iy] = (
                repr(float(v)) for v in change(k, float(fields[ix]), float(fields[iy]))
            )
            return fields

        return every_row(text, row)

    return edit("reference", text_change)


SAME_SPOT = _xy(lambda k, x, y: (100.0, 50.0))
ON_A_LINE = _xy(lambda k, x, y: (x, 0.5 * x + 3.0))


def _plane_params(**params):
    def change(d):
        d["params"].update(params)

    return edit_json("plane_model", change)


def _results(edit_results=None, *, stereo: bool = False):
    """A results folder (tests/conftest.py's builder) with ``edit_results(d)`` applied;
    ``bad`` is its results.json, ``results`` the folder."""

    def build(tmp: Path, valid) -> dict[str, Path]:
        from tests.conftest import build_results

        folder = tmp / "results"
        results = build_results(folder, stereo=stereo)
        if edit_results is not None:
            edit_results(results)
        (folder / "results.json").write_text(json.dumps(results, indent=1))
        return {"bad": folder / "results.json", "results": folder}

    return build


def _fail_the_plane(d):
    """Make the plane section an honest fail (tolerance 0.02 mm), then nothing else."""
    from metro.metrology.deviation import verify_points

    v = d["plane"]["verification"]
    pts = v["points"]
    d["plane"]["verification"] = verify_points(
        [p["id"] for p in pts],
        [p["measured_mm"] for p in pts],
        [p["reference_mm"] for p in pts],
        0.02,
        context=v["context"],
    ).to_dict()
    d["decision"]["tolerance_mm"] = 0.02
    d["verdict"] = "fail"
    d["export"] = {"file": None, "sha256": None, "refused": "verdict 'fail'"}


def _then(*edits):
    def run(d):
        for e in edits:
            e(d)

    return run


def _three_copies(tmp: Path, valid) -> dict[str, Path]:
    image = valid.board_png.read_bytes()
    return {f"copy{k}": data(f"copy{k}.png", image)(tmp, valid)["bad"] for k in range(3)}


def _symlinked_image(tmp: Path, valid) -> dict[str, Path]:
    """An image inside the results folder that is a symbolic link to a file outside it."""
    secret = tmp / "secret.txt"
    secret.write_text("the plant's password\n")
    out = _results(lambda d: d["stereo"]["cameras"][0].update(image="cell/link.png"), stereo=True)(
        tmp, valid
    )
    (out["results"] / "cell" / "link.png").symlink_to(secret)
    return out


CASES = [
    # --- degenerate reference geometry, at every plane model ------------------------------
    *(
        Case(
            f"plane-reference-same-spot-{model.replace(':', '')}",
            f"{PLANE} {model}",
            SAME_SPOT,
            stderr=r"reference \(plane\) points all coincide \(at \(100, 50\)\)",
        )
        for model in ("linear", "affine", "quadratic", "poly:3", "homography", "auto")
    ),
    *(
        Case(
            f"plane-reference-on-a-line-{model}",
            f"{PLANE} {model}",
            ON_A_LINE,
            stderr=r"reference \(plane\) points are collinear",
        )
        for model in ("quadratic", "auto")
    ),
    # --- degenerate models: verify, export (even forced) ----------------------------------
    Case(
        "verify-model-maps-everything-to-one-spot",
        "verify {bad} --image-points {image_points} --reference {reference} --tolerance 2 "
        "-o {tmp}/v.json",
        _plane_params(matrix=[[0.0, 0.0], [0.0, 0.0]]),
        stderr=r"degenerate transform: its matrix is singular",
    ),
    Case(
        "export-forced-model-maps-everything-to-one-spot",
        "export {bad} --verification {verification} -o {tmp}/t.json --force",
        _plane_params(matrix=[[0.0, 0.0], [0.0, 0.0]]),
        stderr=r"degenerate transform: its matrix is singular",
    ),
    Case(
        "export-forced-model-maps-onto-a-line",
        "export {bad} --verification {verification} -o {tmp}/t.json --force",
        _plane_params(matrix=[[0.2, 0.1], [0.4, 0.2]]),
        stderr=r"degenerate transform: its matrix is singular",
    ),
    # --- repeated camera views --------------------------------------------------------------
    Case(
        "camera-three-copies-of-one-image",
        "calibrate camera --board chessboard:9x6:30 {copy0} {copy1} {copy2} -o {tmp}/c.json",
        _three_copies,
        blame="",
        stderr=r"the views are not distinct \(copy1.png repeats copy0.png; copy2.png repeats "
        r"copy0.png",
    ),
    # --- a results.json that contradicts itself --------------------------------------------
    Case(
        "report-verdict-edited-to-pass",
        "report {results} -o {tmp}/r.html",
        _results(_then(_fail_the_plane, lambda d: d.update(verdict="pass"))),
        stderr=r"verdict: is 'pass' but its sections give 'fail'",
    ),
    Case(
        "report-plane-verdict-edited-to-pass",
        "report {results} -o {tmp}/r.html",
        _results(
            _then(_fail_the_plane, lambda d: d["plane"]["verification"].update(verdict="pass"))
        ),
        stderr=r"plane.verification: verdict is 'pass' but its points give 'fail'",
    ),
    Case(
        "report-failing-ids-emptied",
        "report {results} -o {tmp}/r.html",
        _results(
            _then(_fail_the_plane, lambda d: d["plane"]["verification"].update(failing_ids=[]))
        ),
        stderr=r"plane.verification: failing_ids \(empty\) are not the points that fail",
    ),
    Case(
        "report-failed-verification-tolerance-loosened",
        "report {results} -o {tmp}/r.html",
        _results(
            _then(_fail_the_plane, lambda d: d["plane"]["verification"].update(tolerance_mm=10.0))
        ),
        stderr=r"plane.verification: verdict is 'fail' but its points give 'pass'",
    ),
    Case(
        "report-radial-edited",
        "report {results} -o {tmp}/r.html",
        _results(lambda d: d["plane"]["verification"]["points"][0].update(radial_mm=0.0)),
        stderr=r"plane.verification: radial_mm is not \|measured_mm - reference_mm\| at",
    ),
    Case(
        "report-length-verdict-edited",
        "report {results} -o {tmp}/r.html",
        _results(lambda d: d["stereo"]["lengths"].update(verdict="fail"), stereo=True),
        stderr=r"stereo.lengths: verdict is 'fail' but its pairs give 'pass'",
    ),
    Case(
        "report-tolerance-loosened",
        "report {results} -o {tmp}/r.html",
        _results(lambda d: d["plane"]["verification"].update(tolerance_mm=10.0)),
        stderr=r"plane.verification.tolerance_mm: is 10.0 but decision.tolerance_mm is 0.1",
    ),
    Case(
        "report-export-of-a-failed-plane",
        "report {results} -o {tmp}/r.html",
        _results(_then(_fail_the_plane, lambda d: d["export"].update(file="x.json"))),
        stderr=r"export.file: names 'x.json' but the plane verdict is 'fail'",
    ),
    Case(
        "view-verdict-edited-to-pass",
        "view {results} -o {tmp}/r.rrd",
        _results(_then(_fail_the_plane, lambda d: d.update(verdict="pass"))),
        stderr=r"verdict: is 'pass' but its sections give 'fail'",
    ),
    # --- files named by results.json outside the results folder ----------------------------
    *(
        Case(
            f"view-image-{where}",
            "view {results} -o {tmp}/r.rrd",
            combine(
                data("secret.txt", b"the plant's password\n"),
                _results(lambda d, n=name: d["stereo"]["cameras"][0].update(image=n), stereo=True),
            ),
            stderr=r"stereo.cameras\[0\].image: .* lies outside the results folder",
        )
        for where, name in (("parent", "../secret.txt"), ("absolute", "/etc/hostname"))
    ),
    Case(
        "view-image-symlink-out",
        "view {results} -o {tmp}/r.rrd",
        _symlinked_image,
        stderr=r"stereo.cameras\[0\].image: 'cell/link.png' lies outside the results folder",
    ),
    Case(
        "report-exported-transform-absolute",
        "report {results} -o {tmp}/r.html",
        _results(lambda d: d.update(export={"file": "/etc/hostname", "sha256": "x"})),
        stderr=r"export.file: '/etc/hostname' lies outside the results folder",
    ),
]
