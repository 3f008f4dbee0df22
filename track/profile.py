"""Measured track geometry from a CSV file: :class:`TrackProfile` and :func:`read_profile`.

A track-recording car gives the rail's geometry against position. The file has a header line
naming its columns, then one row per position::

    x,vertical,cross-level,alignment
    0.0,0.0,0.0,0.0
    0.25,-1.2e-4,0.0,3.0e-5

``x`` [m] is measured from the first abutment (``docs/model.md``) and must be present, strictly
increasing; any of ``vertical`` [m], ``cross-level`` [rad] and ``alignment`` [m] follow (signs of
the random fields: vertical positive up, cross-level an angle about ``+x``, alignment along
``+y``); a missing field is zero. Blank lines and lines starting with ``#`` are skipped.

The profile is deterministic and used as given, without modulation. Each column is interpolated
by a C² cubic spline (:class:`scipy.interpolate.CubicSpline`, not-a-knot ends), so ``r'`` and
``r''`` (which the rigid contact's wheelset acceleration ``v² r''`` needs) exist; outside the
file's range the profile is zero.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["ProfileError", "TrackProfile", "read_profile", "PROFILE_COLUMNS"]

#: The columns a profile may have besides ``x``, and the irregularity row each fills (rows are
#: alignment ``y``, cross-level ``θ``, vertical ``z``).
PROFILE_COLUMNS = {"alignment": 0, "cross-level": 1, "vertical": 2}


class ProfileError(ValueError):
    """A malformed profile file; the message names the file, the line and the column."""


class TrackProfile:
    """A measured profile, splined; the interface of an irregularity sample.

    Parameters
    ----------
    x : array_like, shape (n,)
        Positions [m], strictly increasing, at least 2.
    values : mapping of str to array_like, shape (n,)
        Columns of :data:`PROFILE_COLUMNS`.
    """

    def __init__(self, x, values):
        from scipy.interpolate import CubicSpline

        self.x = np.asarray(x, dtype=float)
        if self.x.ndim != 1 or self.x.size < 2 or not np.all(np.diff(self.x) > 0):
            raise ProfileError("x must hold at least two strictly increasing positions")
        self.columns = tuple(values)
        self._splines = {}
        for name, col in values.items():
            if name not in PROFILE_COLUMNS:
                raise ProfileError(f"unknown column {name!r} (known: x, "
                                   f"{', '.join(PROFILE_COLUMNS)})")
            self._splines[PROFILE_COLUMNS[name]] = CubicSpline(self.x, np.asarray(col, float))

    @property
    def x_range(self) -> tuple[float, float]:
        return float(self.x[0]), float(self.x[-1])

    def evaluate(self, x):
        """``r, r', r''`` at ``x``, each shape ``(3, *x.shape)`` (rows y, θ, z), zero outside."""
        x = np.asarray(x, dtype=float)
        out = np.zeros((3, 3, *x.shape))
        inside = (x >= self.x[0]) & (x <= self.x[-1])
        xi = x[inside]
        for row, spline in self._splines.items():
            for d in range(3):
                out[d, row][inside] = spline(xi, d)
        return out[0], out[1], out[2]

    def evaluate_moving(self, x0, dx: float, n_instants: int):
        """:meth:`evaluate` at ``x[n, j] = x0[j] + n·dx``, each shape (3, n_instants, n_positions)."""
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        return self.evaluate(x0[None, :] + dx * np.arange(n_instants)[:, None])


def read_profile(path: str | Path) -> TrackProfile:
    """Read and check a profile file (format: the module's docstring).

    Raises
    ------
    ProfileError
        Naming the line and column: no header, no ``x`` column, an unknown or repeated column, a
        row with the wrong number of fields, a field that is not a finite number, an ``x`` that
        does not increase (unsorted or repeated), fewer than two rows.
    FileNotFoundError, OSError
        The file cannot be read.
    """
    path = Path(path)
    header = None
    xs, rows = [], []
    with path.open(encoding="utf-8") as fh:
        for number, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            fields = [f.strip() for f in line.split(",")]
            if header is None:
                header = fields
                seen = set()
                for name in header:
                    if name != "x" and name not in PROFILE_COLUMNS:
                        raise ProfileError(
                            f"{path}, line {number}, column {name!r}: unknown column (known: x, "
                            f"{', '.join(PROFILE_COLUMNS)})")
                    if name in seen:
                        raise ProfileError(f"{path}, line {number}, column {name!r}: repeated")
                    seen.add(name)
                if "x" not in header:
                    raise ProfileError(f"{path}, line {number}, column 'x': missing (the header "
                                       f"names {header})")
                x_col = header.index("x")
                continue
            if len(fields) != len(header):
                raise ProfileError(f"{path}, line {number}: {len(fields)} fields, the header "
                                   f"has {len(header)}")
            values = []
            for name, text in zip(header, fields):
                try:
                    value = float(text)
                except ValueError:
                    value = math.nan
                if not math.isfinite(value):
                    raise ProfileError(f"{path}, line {number}, column {name!r}: {text!r} is "
                                       "not a finite number")
                values.append(value)
            x = values[x_col]
            if xs and not x > xs[-1]:
                raise ProfileError(f"{path}, line {number}, column 'x': {x} does not exceed the "
                                   f"previous {xs[-1]} (x must be sorted, without repeats)")
            xs.append(x)
            rows.append(values)
    if header is None:
        raise ProfileError(f"{path}, line 1: no header line (e.g. 'x,vertical')")
    if len(xs) < 2:
        raise ProfileError(f"{path}: needs at least two rows of data, got {len(xs)}")
    data = np.array(rows)
    return TrackProfile(data[:, x_col], {name: data[:, j] for j, name in enumerate(header)
                                         if name != "x"})
