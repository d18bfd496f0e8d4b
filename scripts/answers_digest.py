"""SHA-256 of every answer the planner gives on the corpora, timings left out.

Run: ``python -m scripts.answers_digest [--save FILE] [--compare FILE] [--only GROUP]``.

A change meant to make the planner faster without changing any answer must leave every
digest printed here the same, byte for byte. The answers hashed, per picture: the
result as the service sends it (``result_to_dict`` with the dual points) without
``timings_ms``, then the raw bytes of its boundary (points, centre of mass, area, the
frame's mask), normals (normals, fit errors) and candidates (every array), and the same
of every entry of ``object_results``; an error is hashed by its code and message.

Groups (each printed with its own digest, then the digest of them all):

- ``silhouettes``: the 208 pictures of ``/work/shared/corpus/silhouettes`` (defaults);
- ``photos``: the 37 photographs of ``/work/shared/corpus/photos``
  (``GraspParams(objects="all")``);
- ``lamp``: ``bench.bench_lamp_corpus``'s scenes (``LAMP_N`` of them, seed 1; defaults);
- ``rails``: every ``RAILS_STEP``-th scene of ``bench.bench_rails`` (defaults);
- ``bench``: the 600 px parts of ``bench.bench_pipeline`` (binary and anti-aliased, both
  profiles; the anti-aliased one also with ``alternatives=4``), ``bench.bench_scene``'s
  1600 x 1200 picture of one 200 px part, its tray with ``objects="all"`` (both profiles)
  and ``bench.bench_scale``'s ``rect 2000``.

``--save`` writes one line per picture (group, name, digest) so that ``--compare`` can
name the pictures whose answer changed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from dualgrasp import DualGraspError, GraspParams, GraspResult, plan_grasp_from_image  # noqa: E402
from dualgrasp._serialize import result_to_dict  # noqa: E402

CORPUS = Path("/work/shared/corpus")
LAMP_N = 240  # bench_lamp_corpus's default count
RAILS_STEP = 8  # 264 of the 2112 rail scenes

Case = tuple[str, Callable[[], bytes], GraspParams]


def _array(h: Any, a: Any) -> None:
    if a is None:
        h.update(b"None")
        return
    arr = np.ascontiguousarray(np.asarray(a))
    h.update(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(arr.tobytes())


def _hash_result(h: Any, r: GraspResult) -> None:
    d = result_to_dict(r, include_dual_points=True)
    d.pop("timings_ms", None)
    h.update(json.dumps(d, allow_nan=True).encode())
    b = r.boundary
    for a in (b.points, b.center_of_mass, b.area, b.on_frame):
        _array(h, a)
    h.update(repr((b.orientation_reversed, b.image_shape, r.work_area)).encode())
    _array(h, r.normals.normals)
    _array(h, r.normals.fit_error)
    c = r.candidates
    for a in (c.index, c.wrench, c.torque, c.dual, c.sign, c.d, c.torque_scale, c.at_infinity):
        _array(h, a)
    for sub in r.object_results:
        if sub is not r:
            _hash_result(h, sub)


def digest(data: bytes, params: GraspParams) -> str:
    h = hashlib.sha256()
    try:
        _hash_result(h, plan_grasp_from_image(data, params))
    except DualGraspError as exc:
        h.update(f"error {exc.code} {exc}".encode())
    return h.hexdigest()


def _file(path: Path) -> Callable[[], bytes]:
    return path.read_bytes


def silhouettes() -> Iterator[Case]:
    for p in sorted((CORPUS / "silhouettes").glob("*.png")):
        yield p.name, _file(p), GraspParams()


def photos() -> Iterator[Case]:
    for p in sorted((CORPUS / "photos").iterdir()):
        if p.suffix.lower() in (".png", ".jpg", ".jpeg"):
            yield p.name, _file(p), GraspParams(objects="all")


def lamp() -> Iterator[Case]:
    from bench.bench_lamp_corpus import corpus
    from tests.lamp_scenes import encode

    for k, scene in enumerate(corpus(LAMP_N, 1)):
        yield f"{k} {scene.name}", lambda s=scene: encode(s), GraspParams()


def rails() -> Iterator[Case]:
    from bench.bench_rails import corpus

    for k, (name, belt) in enumerate(corpus()):
        if k % RAILS_STEP == 0:
            yield f"{k} {name}", belt.encoded, GraspParams()


def bench() -> Iterator[Case]:
    from bench.bench_pipeline import part_png
    from bench.bench_scale import rect_2000
    from bench.bench_scene import small_part_png
    from tests.scenes import encode_png, tray

    for aa in (False, True):
        for profile in ("paper", "robust"):
            yield (
                f"part 600 aa={aa} {profile}",
                lambda a=aa: part_png(a),
                GraspParams(profile=profile),  # type: ignore[arg-type]
            )
    yield "part 600 alternatives=4", lambda: part_png(True), GraspParams(alternatives=4)
    yield "one 200 px part", small_part_png, GraspParams()
    for profile in ("robust", "paper"):
        yield (
            f"tray all {profile}",
            lambda: encode_png(tray()[0]),
            GraspParams(profile=profile, objects="all"),  # type: ignore[arg-type]
        )
    yield "rect 2000", rect_2000, GraspParams()


GROUPS: dict[str, Callable[[], Iterator[Case]]] = {
    "silhouettes": silhouettes,
    "photos": photos,
    "lamp": lamp,
    "rails": rails,
    "bench": bench,
}


def main() -> None:
    cv2.setNumThreads(1)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--save", help="write one line per picture to this file")
    parser.add_argument("--compare", help="name the pictures whose digest differs from FILE's")
    parser.add_argument("--only", action="append", choices=list(GROUPS), help="these groups")
    args = parser.parse_args()
    before: dict[tuple[str, str], str] = {}
    if args.compare:
        for line in Path(args.compare).read_text().splitlines():
            group, name, value = line.split("\t")
            before[group, name] = value
    lines: list[str] = []
    total = hashlib.sha256()
    changed = 0
    for group in args.only or list(GROUPS):
        h = hashlib.sha256()
        n = 0
        for name, make, params in GROUPS[group]():
            value = digest(make(), params)
            h.update(f"{name}\t{value}\n".encode())
            lines.append(f"{group}\t{name}\t{value}")
            n += 1
            old = before.get((group, name))
            if args.compare and old != value:
                changed += 1
                print(f"  CHANGED {group}: {name}", flush=True)
        total.update(f"{group}\t{h.hexdigest()}\n".encode())
        print(f"{group:>12}: {n:4d} pictures  {h.hexdigest()}", flush=True)
    print(f"{'all':>12}: {total.hexdigest()}")
    if args.compare:
        print(f"{changed} pictures changed")
    if args.save:
        Path(args.save).write_text("\n".join(lines) + "\n")
    sys.exit(1 if changed else 0)


if __name__ == "__main__":
    main()
