"""The colour level's cost: the scene and the plan with it and without it, in one process.

Run: ``python -m bench.bench_colour_level [n] [seed] [repeats]``. The first ``n`` pictures
(default 40) of ``tests.shadow_scenes.corpus(n, seed)`` (default seed 1), encoded once,
are decoded and segmented (``find_parts``), and planned (``plan_grasp_from_image``,
``objects="all"``), ``repeats`` times (default 3) each way; the best of the repeats per
picture is printed, with the colour level (``dualgrasp._scene._departure``) and without
it (the baseline: ``_find._colour_level`` replaced by one that adds nothing), and their
ratio. The plan with it also plans the parts it finds.
"""

from __future__ import annotations

import contextlib
import os
import platform
import sys
import time
from collections.abc import Callable
from unittest import mock

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image  # noqa: E402
from dualgrasp._image import decode_picture  # noqa: E402
from dualgrasp._scene import find_parts  # noqa: E402
from tests.shadow_scenes import corpus, encode  # noqa: E402

NO_COLOUR_LEVEL = "dualgrasp._scene._find._colour_level"


def _best_ms(run: Callable[[], None], count: int, repeats: int) -> float:
    """The best of ``repeats`` runs of ``run`` (over ``count`` pictures), ms per picture."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, (time.perf_counter() - start) * 1e3 / count)
    return best


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    data = [encode(scene) for scene in corpus(n, seed)]
    pictures = [decode_picture(d) for d in data]

    def scenes() -> None:
        for grey, colour in pictures:
            with contextlib.suppress(NoObjectError):
                find_parts(grey, colour=colour)

    def plans() -> None:
        for d in data:
            with contextlib.suppress(NoObjectError):
                plan_grasp_from_image(d, GraspParams(objects="all"))

    with_scene, with_plan = _best_ms(scenes, n, repeats), _best_ms(plans, n, repeats)
    with mock.patch(NO_COLOUR_LEVEL, lambda *args: None):
        without_scene, without_plan = _best_ms(scenes, n, repeats), _best_ms(plans, n, repeats)
    print(
        f"machine: {os.cpu_count()} CPUs, {platform.machine()}, Python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}"
    )
    print(f"{n} shadow scenes (seed {seed}), best of {repeats}, ms per picture:")
    for name, on, off in (
        ("find_parts", with_scene, without_scene),
        ("plan", with_plan, without_plan),
    ):
        print(f"  {name:<10} with the colour level {on:7.1f}, without {off:7.1f}, x{on / off:.2f}")


if __name__ == "__main__":
    main()
