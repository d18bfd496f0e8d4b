"""What planning in the part's plane buys on a tilted camera, and what the frame stage costs.

Run: ``python -m bench.bench_frame``. For each plate of ``tests/plate_scenes.py`` (an L of
120 x 80 mm, a triangle, a 12-tooth gear) photographed by a camera tilted 35 degrees into
a 1600 x 1200 anti-aliased picture, prints the Ferrari-Canny epsilon *on the true plate*
(its true edges, normals and centre of mass) of:

- the grasp planned with ``homography=`` (in the plane),
- the grasp planned on the picture without it, its contacts mapped into the plane,
- the reference: planning directly on the true plate's outline at the same resolution,

and how far the picture's centroid, mapped into the plane, lies from the true centre of
mass. Then the time of the frame stage against the whole pipeline, in the same process
(median of repeated runs; load average printed, the machine is shared).
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

import dualgrasp as dg
from tests import plate_scenes as scenes
from tests.test_frame import reference_epsilon, true_epsilon

REPEAT = 5


def main() -> None:
    h = scenes.picture_to_plane()
    cal = dg.Calibration(homography=h)
    to_plane = np.linalg.inv(scenes.camera_homography())
    print(
        f"camera tilted {scenes.TILT_DEG:g} deg, {scenes.WIDTH} x {scenes.HEIGHT} px; "
        "epsilon evaluated on the true plate"
    )
    print(
        f"{'plate':9} {'with H':>8} {'without':>8} {'ratio':>6} {'reference':>9} "
        "  com err (mm) with / without"
    )
    for plate in (p() for p in scenes.PLATES):
        png = scenes.render(plate)
        tilted = dg.plan_grasp_from_image(png, dg.GraspParams(calibration=cal))
        flat = dg.plan_grasp_from_image(png)
        assert tilted.plane is not None
        e_tilted = true_epsilon(plate, [c.world_point for c in tilted.contacts])  # type: ignore[misc]
        mapped = scenes.apply(to_plane, np.array([c.point for c in flat.contacts]))
        e_flat = true_epsilon(plate, [tuple(p) for p in mapped])
        e_ref = reference_epsilon(plate, tilted.plane.scale)
        com_tilted = np.hypot(*(np.array(tilted.plane.center_of_mass) - plate.centroid()))
        com_flat = np.hypot(
            *(scenes.apply(to_plane, np.array([flat.center_of_mass]))[0] - plate.centroid())
        )
        print(
            f"{plate.name:9} {e_tilted:8.4f} {e_flat:8.4f} {e_flat / e_tilted:6.3f} "
            f"{e_ref:9.4f} {com_tilted:13.3f} / {com_flat:.3f}"
        )

    png = scenes.render(scenes.l_plate())
    frame_ms, total_ms, plain_ms = [], [], []
    for _ in range(REPEAT):
        r = dg.plan_grasp_from_image(png, dg.GraspParams(calibration=cal))
        frame_ms.append(r.timings_ms["frame"])
        total_ms.append(r.timings_ms["total"])
        start = time.perf_counter()
        dg.plan_grasp_from_image(png)
        plain_ms.append((time.perf_counter() - start) * 1e3)
    print(
        f"L plate: frame stage {statistics.median(frame_ms):.2f} ms of "
        f"{statistics.median(total_ms):.1f} ms in all with the homography; "
        f"{statistics.median(plain_ms):.1f} ms without (median of {REPEAT}); "
        "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    )


if __name__ == "__main__":
    main()
