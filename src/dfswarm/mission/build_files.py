"""Files a scenario names (rasters for footprints, regions and σ): found relative to the
scenario file, their size and type checked from the header before they are read."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core.footprints import load_raster
from .spec import Invalid, Loc

MIN_RASTER_LIMIT = 4096 * 4096  # pixels always allowed in a raster image
RASTER_CELLS_FACTOR = 16  # else at most this many pixels per grid cell


class FileInputs:
    """Mixed into :class:`dfswarm.mission.build.Builder` (needs ``base`` and ``grid``)."""

    base: Path
    grid: Any

    def _path(self, name: str, loc: Loc) -> Path:
        p = Path(name).expanduser()
        p = p if p.is_absolute() else self.base / p
        if not p.is_file():
            if p.exists():  # /dev/zero, a directory, a pipe: never read (it may not end)
                raise Invalid(loc, f"not a regular file: {p} is {file_kind(p)}")
            raise Invalid(loc, f"file not found: {p}")
        return p

    def _raster(self, path: Path, loc: Loc) -> np.ndarray:
        """Read a raster after checking, from its header, its size and type."""
        limit = max(MIN_RASTER_LIMIT, RASTER_CELLS_FACTOR * self.grid.size)
        if path.suffix.lower() == ".npy":
            try:
                arr = np.load(path, mmap_mode="r", allow_pickle=False)
                shape, kind = arr.shape, arr.dtype.kind
            except (OSError, ValueError) as exc:
                raise Invalid(loc, f"cannot read raster {path}: {exc}") from None
            if kind not in "biuf":
                raise Invalid(
                    loc, f"raster {path} must hold real numbers (its dtype is {arr.dtype})"
                )
        else:
            import warnings

            from PIL import Image, UnidentifiedImageError

            try:
                with warnings.catch_warnings():  # the size is checked just below
                    warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                    with Image.open(path) as img:  # reads the header only
                        shape = img.size
            except Image.DecompressionBombError:
                most = 2 * (Image.MAX_IMAGE_PIXELS or 0)  # raised only when there is a limit
                raise Invalid(
                    loc,
                    f"raster {path} is too large: over {most:,} pixels "
                    f"(at most {limit:,} for this {self.grid.nx} x {self.grid.ny} grid)",
                ) from None
            except (OSError, UnidentifiedImageError) as exc:
                raise Invalid(loc, f"cannot read raster {path}: {exc}") from None
        if math.prod(shape) > limit:
            raise Invalid(
                loc,
                f"raster {path} is too large: {' x '.join(map(str, shape))} pixels "
                f"(at most {limit:,} for this {self.grid.nx} x {self.grid.ny} grid)",
            )
        try:
            return load_raster(path)
        except Exception as exc:  # PIL's DecompressionBombError and friends: still one line
            raise Invalid(loc, str(exc) or type(exc).__name__) from None

    def _image(self, name: str, loc: Loc) -> np.ndarray:
        """A raster for a region or σ: 2-D, finite, >= 0."""
        path = self._path(name, loc)
        try:
            img = self._raster(path, loc)
        except ValueError as exc:
            raise Invalid(loc, str(exc)) from None
        if img.size == 0 or not np.isfinite(img).all() or (img < 0).any():
            raise Invalid(loc, f"raster {path} must be non-empty with finite values >= 0")
        return img


class TableFiles:
    """The files one plug-in table names, for its shape's builder
    (:class:`dfswarm.core.footprints.Files`): paths relative to the scenario file, sizes and
    values checked, problems reported at the table's key."""

    def __init__(self, inputs: FileInputs, values: Mapping[str, Any], loc: Loc) -> None:
        self.inputs, self.values, self.loc = inputs, values, loc
        self.failed: Loc | None = None  # the key whose file the builder read last

    def raster(self, key: str) -> tuple[np.ndarray, str]:
        where = (*self.loc, key)
        name = self.values.get(key)
        if not isinstance(name, str):
            raise Invalid(where, "missing required key")
        path = self.inputs._path(name, where)
        arr = self.inputs._raster(path, where)
        self.failed = where  # a ValueError the footprint raises now is about this file
        return arr, str(path)


def file_kind(path: Path) -> str:
    """What a path that is not a regular file is, in a few words (for an error message)."""
    import stat

    try:
        mode = path.stat().st_mode
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a named pipe"),
             (stat.S_ISSOCK, "a socket"))  # fmt: skip
    return next((what for test, what in kinds if test(mode)), "not a regular file")
