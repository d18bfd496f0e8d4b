"""Named calibrations: one JSON file per camera in ``DUALGRASP_CALIBRATION_DIR``.

``calibration=NAME`` reads ``NAME.json`` (the output of ``dualgrasp calibrate`` or
``POST /v1/calibrate``). Each lookup checks the file's modification time, size and inode
and reads it again when any changed, so a recalibrated cell needs no restart; the file is
small and the lookup runs in the request's thread pool (a sync dependency), never on the
event loop.
"""

from __future__ import annotations

import json
import os
import re
import threading
from pathlib import Path

from dualgrasp import Calibration, InvalidParameterError, calibration_from_dict

from .problems import ProblemError

__all__ = ["CalibrationStore"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")
_MAX_FILE_BYTES = 64 * 1024


class CalibrationStore:
    """Calibrations by name, read from a directory and reloaded when their file changes.

    Parameters
    ----------
    directory : str
        ``DUALGRASP_CALIBRATION_DIR``; empty: no named calibrations.
    """

    def __init__(self, directory: str) -> None:
        self.directory = Path(directory) if directory else None
        self._cache: dict[str, tuple[tuple[int, int, int], Calibration]] = {}
        self._lock = threading.Lock()

    def names(self) -> list[str]:
        """The names of the calibration files, sorted."""
        if self.directory is None:
            return []
        try:
            return sorted(
                p.stem for p in self.directory.iterdir() if p.suffix == ".json" and p.is_file()
            )
        except OSError:
            return []

    def get(self, name: str) -> Calibration:
        """The calibration ``name``, as its file holds it now.

        Raises
        ------
        ProblemError
            422 ``invalid_parameter`` naming ``calibration``: no directory configured, an
            unknown name (with the known ones), or a file that is not a valid calibration.
        """
        if self.directory is None:
            raise ProblemError(
                "invalid_parameter",
                "calibration: no named calibrations on this service (DUALGRASP_CALIBRATION_DIR "
                "is not set); give mm_per_px or homography instead",
            )
        if not _NAME.match(name) or name.endswith(".json"):
            raise self._unknown(name)
        path = self.directory / f"{name}.json"
        try:
            st = os.stat(path)
        except OSError:
            raise self._unknown(name) from None
        key = (st.st_mtime_ns, st.st_size, st.st_ino)
        with self._lock:
            cached = self._cache.get(name)
        if cached is not None and cached[0] == key:
            return cached[1]
        calibration = self._read(path, name, st.st_size)
        with self._lock:
            self._cache[name] = (key, calibration)
        return calibration

    def _read(self, path: Path, name: str, size: int) -> Calibration:
        if size > _MAX_FILE_BYTES:
            raise ProblemError(
                "invalid_parameter", f"calibration {name!r}: the file is over 64 KiB"
            )
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            return calibration_from_dict(doc, name=name)
        except InvalidParameterError as exc:
            raise ProblemError("invalid_parameter", f"calibration {name!r}: {exc.detail}") from None
        except (OSError, UnicodeDecodeError, ValueError, TypeError, RecursionError) as exc:
            # Whatever the file holds (bad UTF-8, not JSON, JSON nested deeper than the
            # parser's recursion limit, arrays numpy cannot shape), it is the file's fault:
            # a 422 naming it, never a 500.
            why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
            raise ProblemError(
                "invalid_parameter", f"calibration {name!r}: the file cannot be read ({why})"
            ) from None

    def _unknown(self, name: str) -> ProblemError:
        known = self.names()
        return ProblemError(
            "invalid_parameter",
            f"calibration: unknown name {name!r}; known: "
            + (", ".join(known) if known else "none"),
            extra={"known": known},
        )
