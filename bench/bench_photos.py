"""The scene stage on the real photographs, against the implementation before its
speed-up, in one process.

Run: ``python -m bench.bench_photos [repeats] [corpus]``. Every picture of ``corpus``
(default ``../shared/corpus/photos``, from the project's root) is decoded once and
segmented (``find_parts``) ``repeats`` times (default 3) each way: as the library does
it, and with ``_edge_evidence`` and ``_carriers`` as they were before
(:mod:`bench.scene_before`, the baseline); each way's scene must be the same, part for
part; each picture is timed as the library does it first, then before (the first
picture also warms the process up). Printed: the best of the repeats per picture for the
slowest ones, the median and the longest over the corpus each way, and their ratios
(before / now: above 1, faster now); then the whole plan
(``plan_grasp_from_image``, ``objects="all"``) of every picture once, as the library
does it: the issue's budget (median 0.5 s, every photo within 2 s) is on that.
"""

from __future__ import annotations

import contextlib
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from unittest import mock

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image  # noqa: E402
from dualgrasp._image import decode_picture  # noqa: E402
from dualgrasp._scene import Scene, find_parts  # noqa: E402

from . import scene_before  # noqa: E402

#: Every module that calls the two functions by the name it imported.
PATCHED = {
    "_edge_evidence": (
        "dualgrasp._scene._regions",
        "dualgrasp._scene._find",
        "dualgrasp._scene._shadow",
        "dualgrasp._scene._departure",
    ),
    "_carriers": ("dualgrasp._scene._regions", "dualgrasp._scene._find"),
}
SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".webp")


@contextlib.contextmanager
def _before() -> Iterator[None]:
    """The scene stage with :mod:`bench.scene_before`'s functions."""
    with contextlib.ExitStack() as stack:
        for name, modules in PATCHED.items():
            for module in modules:
                stack.enter_context(mock.patch(f"{module}.{name}", getattr(scene_before, name)))
        yield


def _best_s(run: Callable[..., object], args: tuple[object, ...], repeats: int) -> float:
    """The best of ``repeats`` calls of ``run(*args)`` (s)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run(*args)
        best = min(best, time.perf_counter() - start)
    return best


def _scene(grey: np.ndarray, colour: np.ndarray | None) -> Scene | None:
    """The picture's scene, ``None`` when it has no part."""
    with contextlib.suppress(NoObjectError):
        return find_parts(grey, colour=colour)
    return None


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    root = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("../shared/corpus/photos")
    files = sorted(p for p in root.iterdir() if p.suffix.lower() in SUFFIXES)
    if not files:
        raise SystemExit(f"no picture in {root}")
    print(
        f"machine: {os.cpu_count()} CPUs, {platform.machine()}, Python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}"
    )
    rows = []
    for path in files:
        grey, colour = decode_picture(path.read_bytes())
        now = _best_s(_scene, (grey, colour), repeats)
        with _before():
            before = _best_s(_scene, (grey, colour), repeats)
            old = _scene(grey, colour)
        new = _scene(grey, colour)
        if (old is None) != (new is None) or (
            old is not None
            and new is not None
            and (old.parts != new.parts or not np.array_equal(old.labels, new.labels))
        ):
            raise SystemExit(f"{path.name}: the scene differs from the baseline's")
        rows.append((now, before, path.name))
    print(f"{len(rows)} pictures of {root}, find_parts, best of {repeats}, s:")
    for now, before, name in sorted(rows)[-6:]:
        print(f"  {name:<34} {now:6.3f}, before {before:6.3f}, before / now x{before / now:.2f}")
    for label, pick in (("median", statistics.median), ("longest", max)):
        now, before = pick(r[0] for r in rows), pick(r[1] for r in rows)
        print(f"  {label:<34} {now:6.3f}, before {before:6.3f}, before / now x{before / now:.2f}")
    plans = []
    for path in files:
        data = path.read_bytes()
        start = time.perf_counter()
        with contextlib.suppress(NoObjectError):
            plan_grasp_from_image(data, GraspParams(objects="all"))
        plans.append((time.perf_counter() - start, path.name))
    longest = max(plans)
    print(
        f"plan_grasp_from_image (objects='all'), once each: median "
        f"{statistics.median(t for t, _ in plans):.3f} s, longest {longest[0]:.3f} s "
        f"({longest[1]})"
    )


if __name__ == "__main__":
    main()
