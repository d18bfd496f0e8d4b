"""Benchmark: what the scene stage (parts, frame, work area) costs.

Run: ``python -m bench.bench_scene``. Two figures:

1. One part: ``plan_grasp_from_image`` on the 600 x 600 part of ``bench_pipeline``
   against the pipeline as it was before the scene stage (segment the whole picture,
   the largest object's boundary, sub-pixel, then the same per-boundary planner),
   run interleaved in the same process on the same bytes: best of 40 runs (CPU time of
   the process, so that other work on the machine weighs less) of the stage that changed
   (from the decoded image to the sub-pixel boundary) and of the total, and whether both
   give the same contacts.
2. ``objects=all`` on the generated 1600 x 1200 tray (eleven parts, ``tests.scenes``):
   the library call in one process, and the whole HTTP request through the service
   with a single worker (in-process ASGI transport, real worker process).

Prints the machine and the load average: other work on the machine shows in the figures.
"""

from __future__ import annotations

import asyncio
import logging
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np

from bench.bench_pipeline import part_png
from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._boundary import boundary_from_mask
from dualgrasp._image import decode_image, otsu_threshold, segment_image
from dualgrasp._planner import _Clock, _part_boundary, _plan
from dualgrasp._scene import choose_part, find_parts, frame_points
from dualgrasp._subpixel import subpixel_boundary
from tests.scenes import TRAY_SIZE, encode_png, render, tray

# CPU time of this process (all its threads) rather than wall time: on a machine shared
# with other work, a process waiting for a core is not charged for the wait.
_now = time.process_time


def before_scene(data: bytes, params: GraspParams) -> tuple[float, float, list[object]]:
    """The pipeline before issue 8 (one object, the frame not excluded): total and
    boundary-stage CPU ms (decode to sub-pixel boundary), and the contacts."""
    start = _now()
    image = decode_image(data)
    decoded = _now()
    level = otsu_threshold(image) if params.profile == "robust" else params.threshold
    mask = segment_image(image, threshold=level, invert=params.invert)
    boundary = boundary_from_mask(mask)
    if params.profile == "robust":
        boundary = subpixel_boundary(boundary, image, level=level)
    bounded = _now()
    clock = _Clock()
    clock.timings_ms.update(decode=0.0, boundary=0.0)
    result = _plan(boundary, params, clock, None)
    end = _now()
    return (end - start) * 1e3, (bounded - decoded) * 1e3, [c.point for c in result.contacts]


def with_scene(data: bytes, params: GraspParams) -> tuple[float, float, list[object]]:
    """Today's ``plan_grasp_from_image``: total and boundary-stage CPU ms (the scene, the
    part's boundary, sub-pixel, the frame marked), and the contacts."""
    start = _now()
    image = decode_image(data)
    decoded = _now()
    scene = find_parts(image, threshold=params.threshold, invert=params.invert)
    part = choose_part(scene.parts)
    params = replace(params, min_area=scene.min_area)
    boundary = _part_boundary(scene, part, None)
    if params.profile == "robust":
        boundary = subpixel_boundary(boundary, scene.edges, level=scene.level)
    boundary = replace(boundary, on_frame=frame_points(boundary.points, scene.roi))
    bounded = _now()
    clock = _Clock()
    clock.timings_ms.update(decode=0.0, boundary=0.0)
    result = _plan(boundary, params, clock, None)
    end = _now()
    # The same steps as plan_grasp_from_image (checked: the same contacts).
    assert [c.point for c in result.contacts] == [
        c.point for c in plan_grasp_from_image(data, params).contacts
    ]
    return (end - start) * 1e3, (bounded - decoded) * 1e3, [c.point for c in result.contacts]


def timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def small_part_png() -> bytes:
    """A camera-sized picture (1600 x 1200) holding one 200 px part: the L of the tray."""
    _, whole, _ = tray()
    img = render([whole[3]], TRAY_SIZE)
    return encode_png((img.astype(np.float64) * (190.0 / 255.0) + 30.0).round().astype(np.uint8))


def one_part(repeat: int = 40) -> None:
    pictures = [
        ("600x600 binary", part_png(False)),
        ("600x600 anti-aliased", part_png(True)),
        ("1600x1200, 200 px part", small_part_png()),
    ]
    for name, data in pictures:
        for profile in ("paper", "robust"):
            params = GraspParams(profile=profile)  # type: ignore[arg-type]
            old, new = [], []
            for _ in range(repeat):  # interleaved: drift in the machine's load hits both
                old.append(before_scene(data, params))
                new.append(with_scene(data, params))
            same = old[0][2] == new[0][2]
            old_total, new_total = min(o[0] for o in old), min(n[0] for n in new)
            old_b, new_b = min(o[1] for o in old), min(n[1] for n in new)
            print(
                f"one part, {name:>22} {profile:>6}: "
                f"boundary stage {old_b:6.2f} -> {new_b:6.2f} ms ({new_b - old_b:+.2f} ms); "
                f"total {old_total:6.2f} -> {new_total:6.2f} ms (ratio {new_total / old_total:.3f})"
                f"; same contacts: {'yes' if same else 'NO'}"
            )


def tray_all(repeat: int = 5) -> None:
    img, _, _ = tray()
    data = encode_png(img)
    for profile in ("robust", "paper"):
        params = GraspParams(profile=profile, objects="all")  # type: ignore[arg-type]
        runs = [timed(lambda p=params: plan_grasp_from_image(data, p)) for _ in range(repeat)]
        result = plan_grasp_from_image(data, params)
        found = sum(r.found for r in result.object_results)
        print(
            f"tray 1600 x 1200, objects=all, {profile:>6}, library: best {min(runs):.0f} ms, "
            f"median {statistics.median(runs):.0f} ms ({len(result.objects)} parts, "
            f"{found} grasped)"
        )
    asyncio.run(_service_tray(data, repeat))


async def _service_tray(data: bytes, repeat: int) -> None:
    import httpx

    from service.app import create_app
    from service.settings import Settings

    app = create_app(Settings(workers=1, timeout_s=30.0))
    # The figures, not the service's access lines, are this benchmark's output.
    logging.getLogger("dualgrasp.access").disabled = True
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://bench") as client:
            runs = []
            for _ in range(repeat + 1):
                start = time.perf_counter()
                r = await client.post(
                    "/v1/grasp",
                    params={"objects": "all"},
                    content=data,
                    headers={"content-type": "image/png"},
                )
                runs.append((time.perf_counter() - start) * 1e3)
                assert r.status_code == 200, r.text
            runs = runs[1:]  # the first warms the worker up
            print(
                f"tray 1600 x 1200, objects=all, robust, HTTP request, one worker: "
                f"best {min(runs):.0f} ms, median {statistics.median(runs):.0f} ms, "
                f"worst {max(runs):.0f} ms"
            )


def main() -> None:
    cv2.setNumThreads(1)  # as in the service's workers
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}; "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    one_part()
    tray_all()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
