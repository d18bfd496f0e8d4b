"""Benchmark: the default (robust) planner at every scale, the inputs of issue 9.

Run: ``python -m bench.bench_scale [--repeat N] [--job] [--input NAME] [--costs-only]``.
Generates, in memory:

- ``part 600``: the 600 x 600 anti-aliased part of ``bench_pipeline`` (p50 of many runs);
- ``part 12 MP``: the same outline at 5x, anti-aliased, rendered natively (4000 x 3000);
- ``rect 17deg 12 MP``: a rectangle turned 17 degrees, anti-aliased, 4000 x 3000;
- ``rect 2000``: a 1333 x 1200 rectangle in a 2000 x 2000 PNG (a RecursionError once);
- ``L nearest``: a 600 x 600 L mask resized with nearest-neighbour to 4000 x 3000 (long
  exact staircases: 226 s once);
- ``ellipse 36 MP``: an ellipse of axis ratio 1.6, anti-aliased, 7344 x 4896;
- ``bar 1e6 x 8``: an 8 px wide bar 1 000 000 px long, refused at the service's default
  point limit (``max_boundary_points=100000``) right after tracing.

For each: the whole request in-process (``plan_grasp_from_image``: decode to result), its
stages, and the ratio to the baseline run in the same process, the PNG decode alone
(``cv2.imdecode``); with ``--job`` also the worker's job (``service.jobs.run_job``: the
same plus JSON encoding). Prints figures; asserts nothing. The load average is printed
first: on a shared machine the figures move with it.

Last, on the 600 px part, what each test added to the default answer costs, against
the whole request: the scene stage's edge evidence of every region
(``_edge_evidence``) and its surround rule (``_refuse_enclosed``: the background fit
from the border and each region's ring), timed inside the requests by wrapping them;
the 10 px finger separation (p50 of the whole request with the default
``min_contact_distance`` against 0, the fingertips' own width still kept apart); the
quality stage's significance test (the probability of force closure and the epsilon's
lower confidence bound, 256 draws each, timed alone on the grasp's contacts); and what
``alternatives=K`` costs (p50 of the whole request with K = 0, 1, 4, 8).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable

# As the service's workers run (service.pool.worker_env): one BLAS / OpenMP thread, set
# before numpy loads; OpenCV's own threads are set to one in main().
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.bench_pipeline import part_png  # noqa: E402
from dualgrasp import (  # noqa: E402
    DualGraspError,
    GraspParams,
    GraspResult,
    plan_grasp_from_image,
)
from dualgrasp._significance import (  # noqa: E402
    closure_probability,
    epsilon_lower_bound,
    look_elsewhere,
)

SERVICE_MAX_BOUNDARY_POINTS = 100_000  # the service's default DUALGRASP_MAX_BOUNDARY_POINTS


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    assert ok
    return buf.tobytes()


def _fill(shape: tuple[int, int], *polys: np.ndarray, aa: bool = True) -> np.ndarray:
    """Polygons filled white (holes black after the first), natively anti-aliased."""
    img = np.zeros(shape, np.uint8)
    shift = 4
    line = cv2.LINE_AA if aa else cv2.LINE_8
    for k, p in enumerate(polys):
        pts = np.round(p * (1 << shift)).astype(np.int32)[:, None]
        cv2.fillPoly(img, [pts], 255 if k == 0 else 0, lineType=line, shift=shift)
    return img


def part_12mp() -> bytes:
    t = np.linspace(0, 2 * np.pi, 16384, endpoint=False)
    r = 5 * (215 + 35 * np.tanh(3 * np.sin(15 * t)) + 20 * np.cos(2 * t))
    outer = np.column_stack((2000 + r * np.cos(t), 1500 + 0.8 * r * np.sin(t)))
    hole = np.column_stack((2150 + 200 * np.cos(t), 1450 + 150 * np.sin(t)))
    return _png(_fill((3000, 4000), outer, hole))


def rect17_12mp() -> bytes:
    a = np.deg2rad(17.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    corners = np.array([[-1, -0.6], [1, -0.6], [1, 0.6], [-1, 0.6]]) * 1000.0
    return _png(_fill((3000, 4000), corners @ rot.T + [2000.0, 1500.0]))


def rect_2000() -> bytes:
    img = np.zeros((2000, 2000), np.uint8)
    img[400:1600, 333:1666] = 255
    return _png(img)


def l_nearest() -> bytes:
    c = 300.0
    l_mask = np.array([[-0.5, -0.5], [0.0, -0.5], [0.0, 0.1], [0.5, 0.1], [0.5, 0.5], [-0.5, 0.5]])
    small = _fill((600, 600), l_mask * 500.0 + c, aa=False)
    return _png(cv2.resize(small, (4000, 3000), interpolation=cv2.INTER_NEAREST))


def ellipse_36mp() -> bytes:
    t = np.linspace(0, 2 * np.pi, 16384, endpoint=False)
    outline = np.column_stack((3672 + 3000 * np.cos(t), 2448 + 1875 * np.sin(t)))
    return _png(_fill((4896, 7344), outline))


def bar() -> bytes:
    img = np.zeros((1_000_000, 8), np.uint8)
    img[2:-2, 2:6] = 255
    return _png(img)


INPUTS: list[tuple[str, Callable[[], bytes]]] = [
    ("part 600", lambda: part_png(True)),
    ("part 12 MP", part_12mp),
    ("rect 17deg 12 MP", rect17_12mp),
    ("rect 2000", rect_2000),
    ("L nearest", l_nearest),
    ("ellipse 36 MP", ellipse_36mp),
    ("bar 1e6 x 8", bar),
]


def _decode(data: bytes) -> object:
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


def _timed(fn: Callable[[], object]) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def _plan(data: bytes) -> GraspResult | str:
    try:
        return plan_grasp_from_image(data, max_boundary_points=SERVICE_MAX_BOUNDARY_POINTS)
    except DualGraspError as exc:
        return exc.code


def _job_seconds(data: bytes) -> float:
    from service.jobs import Job, run_job

    job = Job(
        kind="image",
        data=data,
        params={},
        center_of_mass=None,
        output="json",
        include_dual_points=False,
        max_pixels=40_000_000,
        max_boundary_points=SERVICE_MAX_BOUNDARY_POINTS,
    )
    start = time.perf_counter()
    reply = run_job(job)
    assert reply.ok or reply.code
    return time.perf_counter() - start


def _load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> None:
    cv2.setNumThreads(1)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per big input (best kept)")
    parser.add_argument("--small-repeat", type=int, default=40, help="runs of the 600 px part")
    parser.add_argument("--job", action="store_true", help="also time the worker's job")
    parser.add_argument(
        "--costs-only", action="store_true", help="only the added tests' costs (600 px part)"
    )
    parser.add_argument(
        "--input", action="append", choices=[name for name, _ in INPUTS], help="only these inputs"
    )
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}; "
        f"load average {_load()}"
    )
    inputs = [(n, m) for n, m in INPUTS if args.input is None or n in args.input]
    for name, make in [] if args.costs_only else inputs:
        data = make()
        decode = min(_timed(lambda d=data: _decode(d))[0] for _ in range(3))
        runs = args.small_repeat if name == "part 600" else args.repeat
        times: list[float] = []
        result: GraspResult | str = ""
        for _ in range(runs):
            start = time.perf_counter()
            result = _plan(data)
            times.append(time.perf_counter() - start)
        figure = statistics.median(times) if name == "part 600" else min(times)
        label = "p50" if name == "part 600" else "best"
        line = (
            f"{name:>17}: {len(data) / 1e3:8.0f} kB, whole request {label} "
            f"{figure * 1e3:8.1f} ms, x{figure / decode:5.1f} the PNG decode "
            f"({decode * 1e3:.1f} ms)"
        )
        if isinstance(result, str):
            line += f"; refused: {result}"
        else:
            stages = " ".join(f"{k}={v:.0f}" for k, v in result.timings_ms.items() if k != "total")
            line += (
                f"; {result.search.boundary_points} boundary points, "
                f"{result.search.candidates} candidates, found {result.found}, "
                f"epsilon {result.quality.epsilon:.3f}; stages ms (last run): {stages}"
            )
        if args.job:
            job = min(_job_seconds(data) for _ in range(min(runs, 3)))
            line += f"; worker job {job * 1e3:.1f} ms"
        print(line, flush=True)
    _significance_and_alternatives(args.small_repeat)
    print(f"load average after: {_load()}")


def _p50(fn: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _scene_tests(data: bytes, runs: int) -> None:
    """What the scene stage's edge evidence and surround rule cost, timed inside the
    whole requests (their p50 per request, and its share of the request's p50)."""
    from dualgrasp._scene import _find

    spent = {"_edge_evidence": 0.0, "_refuse_enclosed": 0.0}
    depth = [0]  # the surround rule's own edge evidence (of carriers) counts as its own

    def timed(name: str, fn: Callable[..., object]) -> Callable[..., object]:
        def run(*args: object, **kwargs: object) -> object:
            if name == "_edge_evidence" and depth[0]:
                return fn(*args, **kwargs)
            depth[0] += name == "_refuse_enclosed"
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - start
                depth[0] -= name == "_refuse_enclosed"

        return run

    originals = {name: getattr(_find, name) for name in spent}
    per_run: dict[str, list[float]] = {name: [] for name in spent}
    wholes: list[float] = []
    try:
        for name, fn in originals.items():
            setattr(_find, name, timed(name, fn))
        for _ in range(runs):
            for name in spent:
                spent[name] = 0.0
            start = time.perf_counter()
            plan_grasp_from_image(data)
            wholes.append(time.perf_counter() - start)
            for name in spent:
                per_run[name].append(spent[name])
    finally:
        for name, fn in originals.items():
            setattr(_find, name, fn)
    whole = statistics.median(wholes)
    for name, label in (
        ("_edge_evidence", "edge evidence of every region"),
        ("_refuse_enclosed", "surround rule (background fit from the border, rings)"),
    ):
        cost = statistics.median(per_run[name])
        print(
            f"scene stage's {label} on the 600 px part: {cost * 1e3:.2f} ms, "
            f"{100 * cost / whole:.1f} % of the whole request (p50 {whole * 1e3:.1f} ms)"
        )


def _significance_and_alternatives(runs: int) -> None:
    """The cost of the tests added to the default answer (the scene's edge evidence and
    surround rule, the finger separation, the significance test) and of
    ``alternatives`` on the 600 px part."""
    data = part_png(True)
    result = plan_grasp_from_image(data)
    _scene_tests(data, runs)
    # Interleaved, so that drift in the machine's load weighs on both alike.
    apart = GraspParams(min_contact_distance=0.0)
    both: tuple[list[float], list[float]] = ([], [])
    for _ in range(runs):
        for times, params in zip(both, (None, apart), strict=True):
            start = time.perf_counter()
            plan_grasp_from_image(data, params)
            times.append(time.perf_counter() - start)
    whole, closer = (statistics.median(times) for times in both)
    print(
        f"10 px finger separation on the 600 px part: whole request p50 {whole * 1e3:.1f} ms "
        f"against {closer * 1e3:.1f} ms with min_contact_distance=0: "
        f"{(whole - closer) * 1e3:+.2f} ms, x{whole / closer:.3f}"
    )
    if result.found:
        at = np.array([c.index for c in result.contacts])
        b, n = result.boundary, result.normals.normals[at]
        rel = b.points[at] - b.center_of_mass
        sigma = np.full(4, np.radians(result.quality.normal_sigma_deg))
        spread = sigma * look_elsewhere(result.search.candidates)
        rho = result.quality.torque_scale

        def test() -> None:
            closure_probability(rel, n, spread, rho)
            epsilon_lower_bound(rel, n, sigma, rho)

        cost = _p50(test, 200)
        print(
            f"significance test on the 600 px part: {cost * 1e3:.2f} ms, "
            f"{100 * cost / whole:.1f} % of the whole request (p50 {whole * 1e3:.1f} ms)"
        )
    for k in (1, 4, 8):
        params = GraspParams(alternatives=k)
        got = plan_grasp_from_image(data, params)
        with_k = _p50(lambda p=params: plan_grasp_from_image(data, p), max(runs // 4, 5))
        print(
            f"alternatives={k}: {len(got.alternatives)} found, whole request p50 "
            f"{with_k * 1e3:.1f} ms, x{with_k / whole:.2f} of alternatives=0 "
            f"(the alternatives stage {got.timings_ms.get('alternatives', 0.0):.1f} ms)"
        )


if __name__ == "__main__":
    main()
