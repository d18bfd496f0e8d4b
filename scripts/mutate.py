"""Mutation testing: plant small bugs in a module, run that module's own tests, count kills.

A small runner of our own (no dependency beyond the test extra): it parses a module,
lists every place where one of these mutations applies, draws a seeded sample of them,
and for each one writes the mutated module into a copy of the repository and runs the
module's own test files there (``MODULE_TESTS``) with ``pytest -x``. A mutant is *killed*
when the tests fail (or error, or exceed the time limit), *survives* when they pass. The
kill rate per module is printed at the end, with every survivor (file, line, mutation)
to write a test for, or to show equivalent.

Mutations (the kinds of bug an audit plants by hand):

- ``compare``: a comparison flipped (``<`` to ``>=``, ``==`` to ``!=``, ...) or its
  boundary moved (``<`` to ``<=``, ``>`` to ``>=`` and back);
- ``constant``: an integer constant off by one (``n`` to ``n + 1`` and ``n - 1``), a
  float constant by 10 % (``x`` to ``1.1 x``);
- ``arith``: ``+`` and ``-`` swapped, ``*`` and ``/`` swapped;
- ``boolean``: ``and`` and ``or`` swapped, a ``not`` dropped;
- ``swap``: the first two positional arguments of a call swapped;
- ``drop``: a call made for its effect (a statement of its own) dropped.

Docstrings, ``__all__``, annotations and ``raise`` statements' messages are not
mutated. Not part of CI (a module takes minutes); its latest figures are in
docs/testing.md. Usage::

    .venv/bin/python scripts/mutate.py dualgrasp/_frame.py service/calibrations.py \\
        --per-module 20 --seed 1

The repository itself is never modified: every mutant is written into a temporary copy.

Equivalent mutants (a change no caller can observe: an argument swap of a commutative
call, a bound that a later clip masks) are listed, each with the argument that shows it
equivalent, in ``scripts/equivalent-mutants/<module>.toml`` (``dualgrasp._frame.toml``
for ``dualgrasp/_frame.py``), as mutation-testing tools do with their "no mutate" marks,
but per mutation rather than per line::

    [[mutant]]
    line = "lo = np.clip(t, 0, None)"   # the source line, stripped of indentation
    mutation = "constant (0 -> -1)"     # as printed: kind (description)
    reason = "t >= 0 here: ..."         # why no caller can tell the difference

A line holding the same mutation twice (two calls whose arguments can be swapped) takes
``column = N`` too, the mutated node's offset in the line (``--list`` prints it); the
same line in several functions takes ``function = "name"``, the innermost ``def``
around it. They
are left out before the sample is drawn, so a module's rate is over the mutants that
can be caught; the count left out is printed, and an entry that no longer matches a
mutant is reported (stale) so the list follows the code.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The test files that are each module's own (what a change to the module must keep
#: green); pytest ``-k`` expressions after a ``::``. Every module of ``dualgrasp/`` and
#: ``service/`` is listed (the entry points and package fronts with their callers' tests).
#: The scene package's modules each have their own tests, the fast focused files first
#: (``pytest -x`` stops at the first failure: a mutant is mostly killed in seconds), the
#: whole-pipeline scene files last.
_SCENE_FOCUSED = [
    "tests/test_scene_fragments.py",
    "tests/test_scene_shadow.py",
    "tests/test_scene_surround.py",
    "tests/test_scene_support.py",
]

MODULE_TESTS: dict[str, list[str]] = {
    "dualgrasp/_arrays.py": ["tests/test_arrays.py"],
    "dualgrasp/_best.py": ["tests/test_best_fast.py"],
    "dualgrasp/_boundary.py": ["tests/test_boundary.py"],
    "dualgrasp/_calibration.py": ["tests/test_calibration.py"],
    "dualgrasp/_chessboard.py": ["tests/test_calibration.py", "tests/test_frame.py::board"],
    "dualgrasp/_cli.py": ["tests/test_cli.py"],
    "dualgrasp/_closure.py": ["tests/test_search.py", "tests/test_paper.py"],
    "dualgrasp/_constraints.py": ["tests/test_constraints.py"],
    "dualgrasp/_dual.py": ["tests/test_dual.py"],
    "dualgrasp/_frame.py": ["tests/test_frame.py"],
    "dualgrasp/_image.py": ["tests/test_image.py", "tests/test_image_orientation.py"],
    "dualgrasp/_normals.py": ["tests/test_normals.py", "tests/test_robust_normals.py"],
    "dualgrasp/_overlay.py": ["tests/test_overlay.py"],
    "dualgrasp/_planner.py": [
        "tests/test_planner.py",
        "tests/test_api.py",
        "tests/test_reasons.py",
        "tests/test_significance.py",
        "tests/test_alternatives.py",
    ],
    "dualgrasp/_quality.py": ["tests/test_quality.py"],
    "dualgrasp/_scene/_belt.py": [
        "tests/test_scene_belt.py",
        "tests/test_scene_rails.py",
        "tests/test_scene.py::belt",
    ],
    "dualgrasp/_scene/_find.py": [
        "tests/test_scene_find.py",
        "tests/test_scene_holes.py",
        *_SCENE_FOCUSED,
        "tests/test_scene_colour.py",
        "tests/test_scene_fiducials.py",
        "tests/test_scene_split.py",
        "tests/test_scene_shadow_split.py",
        "tests/test_scene_evidence.py",
        "tests/test_scene.py",
        "tests/test_scene_rails.py",
        "tests/test_scene_lamp.py",
        "tests/test_scene_colour_level.py",  # the colour level's judge is find_parts'
        "tests/test_scene_grains.py",
    ],
    "dualgrasp/_scene/_light.py": [
        "tests/test_scene_light.py",
        "tests/test_scene_light_edges.py",
        "tests/test_scene_shadow.py",
        "tests/test_scene_evidence.py",
        "tests/test_scene_lamp.py",
        "tests/test_scene.py",
        "tests/test_scene_rails.py::lamp or dark_plate",
    ],
    "dualgrasp/_scene/_regions.py": [
        "tests/test_scene_regions.py",
        "tests/test_scene_holes.py",
        *_SCENE_FOCUSED,
        "tests/test_scene_evidence.py",
        "tests/test_scene_lamp.py",
        "tests/test_scene.py",
    ],
    "dualgrasp/_scene/_select.py": [
        "tests/test_scene_select.py",
        "tests/test_scene.py",
        "tests/test_scene_rails.py::point_on_a_rail or work_area",
    ],
    "dualgrasp/_scene/_split.py": ["tests/test_scene_split.py"],
    "dualgrasp/_scene/_shadow.py": ["tests/test_scene_shadow_split.py"],
    "dualgrasp/_scene/_departure.py": [
        "tests/test_scene_colour_level.py",
        "tests/test_scene_colour.py::grey_object",
        "tests/test_scene.py::tables_grey",
    ],
    "dualgrasp/_scene/_colour.py": ["tests/test_scene_colour.py"],
    "dualgrasp/_scene/_fiducials.py": ["tests/test_scene_fiducials.py"],
    "dualgrasp/_keepout.py": ["tests/test_cell.py"],
    "dualgrasp/_regions.py": ["tests/test_cell.py"],
    "dualgrasp/_cell.py": ["tests/test_cell.py", "tests/test_service_cell.py"],
    "dualgrasp/_reasons.py": ["tests/test_reasons.py", "tests/test_significance.py"],
    "dualgrasp/_search.py": ["tests/test_search.py", "tests/test_paper.py"],
    "dualgrasp/_significance.py": ["tests/test_significance.py"],
    "dualgrasp/_serialize.py": ["tests/test_serialize.py"],
    "dualgrasp/_subpixel.py": ["tests/test_robust_normals.py"],
    "dualgrasp/_types.py": ["tests/test_types.py", "tests/test_api.py"],
    "dualgrasp/client.py": ["tests/test_client.py::not live and not server"],
    "service/app.py": ["tests/test_service_api.py", "tests/test_ui.py"],
    "service/auth.py": ["tests/test_service_api.py::api_key or v1_route"],
    "service/calibrations.py": ["tests/test_service_calibration.py"],
    "service/errors.py": ["tests/test_service_errors.py"],
    "service/jobs.py": ["tests/test_service_jobs.py", "tests/test_service_pool.py"],
    "service/limits.py": ["tests/test_service_api.py", "tests/test_service_overload.py"],
    "service/log.py": ["tests/test_service_log.py"],
    "service/metrics.py": ["tests/test_service_api.py::metrics"],
    "service/middleware.py": ["tests/test_service_api.py", "tests/test_service_overload.py"],
    "service/models.py": ["tests/test_service_openapi.py", "tests/test_service_api.py"],
    "service/openapi.py": ["tests/test_service_openapi.py"],
    "service/protocol.py": ["tests/test_service_protocol.py"],
    "service/params.py": ["tests/test_service_api.py", "tests/test_service_scene.py"],
    "service/pool.py": ["tests/test_service_pool.py"],
    "service/problems.py": ["tests/test_docs.py::errors_table", "tests/test_service_api.py"],
    "service/settings.py": ["tests/test_service_settings.py"],
    "service/ui.py": ["tests/test_ui.py"],
    "service/_worker.py": ["tests/test_service_worker.py"],
    # The entry points and the package fronts: what little they decide (an exit status,
    # a re-export, the schema file's text) their callers' tests see.
    "dualgrasp/__init__.py": ["tests/test_api.py"],
    "dualgrasp/__main__.py": ["tests/test_cli.py"],
    "dualgrasp/_errors.py": ["tests/test_api.py"],
    "dualgrasp/_scene/__init__.py": ["tests/test_scene.py"],
    "service/__init__.py": ["tests/test_service_api.py"],
    "service/__main__.py": ["tests/test_service_main.py", "tests/test_service_settings.py"],
    "service/openapi_export.py": ["tests/test_service_openapi.py"],
    "service/_testhold.py": ["tests/test_service_testhold.py", "tests/test_service_api.py::hold"],
}

_FLIP = {
    ast.Lt: ast.GtE, ast.GtE: ast.Lt, ast.Gt: ast.LtE, ast.LtE: ast.Gt,
    ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is,
    ast.In: ast.NotIn, ast.NotIn: ast.In,
}  # fmt: skip
_BOUNDARY = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt}
_ARITH = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One mutation: the source span it replaces and the text it puts there."""

    kind: str
    line: int
    col: int
    end_line: int
    end_col: int
    replacement: str
    description: str

    def apply(self, source: str) -> str:
        lines = source.splitlines(keepends=True)
        start = sum(len(x) for x in lines[: self.line - 1]) + _byte_to_char(
            lines[self.line - 1], self.col
        )
        end = sum(len(x) for x in lines[: self.end_line - 1]) + _byte_to_char(
            lines[self.end_line - 1], self.end_col
        )
        return source[:start] + self.replacement + source[end:]


def _byte_to_char(line: str, offset: int) -> int:
    """ast offsets count UTF-8 bytes."""
    return len(line.encode("utf-8")[:offset].decode("utf-8", errors="ignore"))


def _skipped_nodes(tree: ast.AST) -> set[int]:
    """ids of nodes never mutated: docstrings, ``__all__``, annotations, raise messages."""
    skip: set[int] = set()

    def mark(node: ast.AST | None) -> None:
        if node is not None:
            skip.update(id(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            value = body[0].value
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                mark(body[0])
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                mark(node)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.arg):
            mark(node.annotation)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            mark(node.returns)
        if isinstance(node, ast.Raise):
            mark(node.exc)
        if isinstance(node, ast.JoinedStr):
            mark(node)
    return skip


def mutants(source: str) -> list[Mutant]:
    """Every mutation that applies to ``source``, in source order."""
    tree = ast.parse(source)
    skip = _skipped_nodes(tree)
    out: list[Mutant] = []

    def span(node: ast.AST) -> tuple[int, int, int, int]:
        return (
            node.lineno,  # type: ignore[attr-defined]
            node.col_offset,  # type: ignore[attr-defined]
            node.end_lineno,  # type: ignore[attr-defined]
            node.end_col_offset,  # type: ignore[attr-defined]
        )

    def add(kind: str, node: ast.AST, new: ast.AST, what: str) -> None:
        try:
            text = ast.unparse(new)
        except Exception:  # pragma: no cover - an exotic node
            return
        if isinstance(new, ast.expr) and not isinstance(new, ast.Constant | ast.Name):
            text = f"({text})"
        out.append(Mutant(kind, *span(node), text, what))

    for node in ast.walk(tree):
        if id(node) in skip or not hasattr(node, "lineno"):
            continue
        if isinstance(node, ast.Compare) and len(node.ops) == 1:
            op = type(node.ops[0])
            for table, kind in ((_FLIP, "flip"), (_BOUNDARY, "boundary")):
                if op in table:
                    flipped = ast.Compare(node.left, [table[op]()], node.comparators)
                    add("compare", node, flipped, f"{kind} {op.__name__} -> {table[op].__name__}")
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float):
            v = node.value
            assert isinstance(v, int | float)  # not bool: type() is exact
            if isinstance(v, int):
                for d in (1, -1):
                    add("constant", node, ast.Constant(v + d), f"{v} -> {v + d}")
            elif v != 0.0:
                add("constant", node, ast.Constant(v * 1.1), f"{v} -> {v * 1.1:g}")
        elif isinstance(node, ast.BinOp) and type(node.op) in _ARITH:
            new_op = _ARITH[type(node.op)]()
            add("arith", node, ast.BinOp(node.left, new_op, node.right),
                f"{type(node.op).__name__} -> {type(new_op).__name__}")  # fmt: skip
        elif isinstance(node, ast.BoolOp):
            other = ast.Or() if isinstance(node.op, ast.And) else ast.And()
            add("boolean", node, ast.BoolOp(other, node.values),
                f"{type(node.op).__name__} -> {type(other).__name__}")  # fmt: skip
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            add("boolean", node, node.operand, "not dropped")
        elif isinstance(node, ast.Call) and len(node.args) >= 2:
            a, b = node.args[0], node.args[1]
            plain = not any(isinstance(x, ast.Starred) for x in (a, b))
            if plain and ast.dump(a) != ast.dump(b):
                swapped = ast.Call(node.func, [b, a, *node.args[2:]], node.keywords)
                add("swap", node, swapped, "first two arguments swapped")
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call | ast.Await):
            out.append(Mutant("drop", *span(node), "pass", "call dropped"))
    out.sort(key=lambda m: (m.line, m.col, m.kind, m.replacement))
    return out


def _copy_tree(dest: Path) -> None:
    for name in ("dualgrasp", "service", "tests", "openapi", "deploy", "docs", "bench"):
        if (ROOT / name).exists():
            shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "Dockerfile", "compose.yaml", "constraints.txt"):
        if (ROOT / name).exists():
            shutil.copy2(ROOT / name, dest / name)


def _check_imports_from(copy: Path) -> None:
    """The tests run in the copy must import the copy's packages, not the installed ones
    (an editable install points at the repository)."""
    env = {**os.environ, "PYTHONPATH": str(copy)}
    code = "import dualgrasp, service; print(dualgrasp.__file__); print(service.__file__)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=copy, env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    if not all(Path(f).resolve().is_relative_to(copy.resolve()) for f in out):
        raise SystemExit(f"the copy's packages are not the ones imported: {out}")


def _pytest_args(specs: list[str]) -> list[list[str]]:
    """One pytest argument list per test spec (``file`` or ``file::-k expression``)."""
    runs = []
    for spec in specs:
        path, _, expr = spec.partition("::")
        runs.append([path, *(["-k", expr] if expr else [])])
    return runs


def run_tests(copy: Path, specs: list[str], limit_s: float) -> tuple[bool, float]:
    """Whether the tests pass in ``copy``, and how long they took (s).

    Only the plugins the tests need are loaded (pytest's start is most of a small test
    file's time); each run is a session of its own, killed whole (the service's worker
    processes too) past ``limit_s``.
    """
    env = {
        **os.environ,
        "PYTHONPATH": str(copy),
        "PYTHONDONTWRITEBYTECODE": "1",
        "PYTEST_DISABLE_PLUGIN_AUTOLOAD": "1",
    }
    start = time.perf_counter()
    for args in _pytest_args(specs):
        left = limit_s - (time.perf_counter() - start)
        if left <= 0:
            return False, time.perf_counter() - start
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
               "-p", "anyio", "-p", "pytest_timeout", "--timeout", "120", *args]  # fmt: skip
        proc = subprocess.Popen(
            cmd, cwd=copy, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
        try:
            rc = proc.wait(timeout=left)
        except subprocess.TimeoutExpired:
            rc = -1
        finally:
            # Whatever the run left behind in its session (a worker process) goes too.
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        if rc != 0:
            return False, time.perf_counter() - start
    return True, time.perf_counter() - start


EQUIVALENT_DIR = ROOT / "scripts" / "equivalent-mutants"


def _equivalent_file(module: str) -> Path:
    return EQUIVALENT_DIR / (module.removesuffix(".py").replace("/", ".") + ".toml")


def equivalent(module: str, source: str, found: list[Mutant]) -> tuple[set[Mutant], list[str]]:
    """The mutants of ``module`` listed as equivalent, and the listed entries (as text)
    that match no mutant of today's source (stale)."""
    path = _equivalent_file(module)
    if not path.exists():
        return set(), []
    entries = tomllib.loads(path.read_text(encoding="utf-8")).get("mutant", [])
    lines = source.splitlines()
    where = _functions(source)
    matched: set[Mutant] = set()
    stale: list[str] = []
    for entry in entries:
        if not str(entry.get("reason", "")).strip():
            raise SystemExit(f"{path}: an entry without a reason: {entry}")
        hits = {
            m
            for m in found
            if lines[m.line - 1].strip() == entry["line"]
            and f"{m.kind} ({m.description})" == entry["mutation"]
            and entry.get("column", m.col) == m.col
            and entry.get("function", where.get(m.line)) == where.get(m.line)
        }
        if not hits:
            stale.append(f"{entry['line']!r}: {entry['mutation']}")
        matched |= hits
    return matched, stale


def _functions(source: str) -> dict[int, str]:
    """The innermost function (``def``) around each line of ``source``, by line number."""
    out: dict[int, tuple[int, str]] = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            span = node.end_lineno - node.lineno  # type: ignore[operator]
            for line in range(node.lineno, node.end_lineno + 1):  # type: ignore[operator]
                if line not in out or span < out[line][0]:
                    out[line] = (span, node.name)
    return {line: name for line, (_, name) in out.items()}


def sample(all_mutants: list[Mutant], n: int, seed: int, module: str) -> list[Mutant]:
    rng = random.Random(f"{seed}:{module}")
    if n <= 0 or n >= len(all_mutants):
        return list(all_mutants)
    return sorted(rng.sample(all_mutants, n), key=lambda m: (m.line, m.col))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("modules", nargs="*", help="modules (paths); default: every one mapped")
    parser.add_argument("--per-module", type=int, default=20, help="mutants drawn per module")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    parser.add_argument(
        "--lines",
        metavar="FIRST-LAST",
        help="only mutants on these lines (the lines a change touched; one module)",
    )
    args = parser.parse_args(argv)
    lines_range: tuple[int, int] | None = None
    if args.lines:
        first, _, last = args.lines.partition("-")
        if not (first.isdigit() and last.isdigit()) or len(args.modules) != 1:
            parser.error("--lines takes FIRST-LAST (line numbers) and one module")
        lines_range = (int(first), int(last))
    # Stopped by a signal, the copy is still removed and no test run is left behind.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    modules = args.modules or list(MODULE_TESTS)
    unknown = [m for m in modules if m not in MODULE_TESTS]
    if unknown:
        parser.error(f"no tests mapped for {', '.join(unknown)} (see MODULE_TESTS)")
    summary: list[tuple[str, int, int, int, list[Mutant]]] = []
    by_time: list[str] = []
    with tempfile.TemporaryDirectory(prefix="dualgrasp-mutate-") as tmp:
        copy = Path(tmp)
        _copy_tree(copy)
        _check_imports_from(copy)
        for module in modules:
            source = (ROOT / module).read_text(encoding="utf-8")
            found = mutants(source)
            same, stale = equivalent(module, source, found)
            for entry in stale:
                print(f"{module}: stale equivalent-mutant entry {entry}", flush=True)
            candidates = [m for m in found if m not in same]
            if lines_range is not None:
                candidates = [m for m in candidates if lines_range[0] <= m.line <= lines_range[1]]
            drawn = sample(candidates, args.per_module, args.seed, module)
            if args.list:
                lines = source.splitlines()
                for m in drawn:
                    print(f"{module}:{m.line}:{m.col}: {m.kind} ({m.description}): "
                          f"{lines[m.line - 1].strip()}")  # fmt: skip
                continue
            specs = MODULE_TESTS[module]
            ok, base_s = run_tests(copy, specs, 3600.0)
            if not ok:
                print(f"{module}: its tests fail unmutated; skipped", flush=True)
                continue
            limit = max(60.0, 3.0 * base_s)
            killed = 0
            survivors: list[Mutant] = []
            print(f"{module}: {len(found)} mutants ({len(same)} listed equivalent), "
                  f"{len(drawn)} drawn; tests {base_s:.0f} s", flush=True)  # fmt: skip
            target = copy / module
            for k, m in enumerate(drawn, 1):
                try:
                    mutated = m.apply(source)
                    compile(mutated, module, "exec")
                except SyntaxError:
                    continue  # not a program: no mutant
                target.write_text(mutated, encoding="utf-8")
                try:
                    passed, took = run_tests(copy, specs, limit)
                finally:
                    target.write_text(source, encoding="utf-8")
                # A kill by the time limit alone may be the machine's load, not the
                # tests: it is named so that it can be run again on a quieter machine.
                timed_out = not passed and took >= 0.99 * limit
                verdict = (
                    "survived" if passed else "killed by the time limit" if timed_out else "killed"
                )
                killed += not passed
                if timed_out:
                    by_time.append(f"{module}:{m.line}: {m.kind} ({m.description})")
                if passed:
                    survivors.append(m)
                print(f"  [{k}/{len(drawn)}] {module}:{m.line} {m.kind} ({m.description}): "
                      f"{verdict} in {took:.0f} s", flush=True)  # fmt: skip
            summary.append((module, len(found), len(drawn), killed, survivors))
    if args.list:
        return 0
    print("\nmodule                        mutants  drawn  killed  kill rate")
    for module, n_all, n_drawn, killed, survivors in summary:
        tried = killed + len(survivors)
        rate = 100.0 * killed / tried if tried else float("nan")
        print(f"{module:30s} {n_all:7d} {n_drawn:6d} {killed:7d}  {rate:8.0f} %")
    for module, *_, survivors in summary:
        for m in survivors:
            print(f"survived: {module}:{m.line}: {m.kind} ({m.description})")
    for entry in by_time:
        print(f"killed by the time limit only (run again unloaded): {entry}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
