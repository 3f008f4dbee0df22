"""HDF5 result files, exactly as ``docs/interfaces.md`` lays them out.

Root attributes: ``study`` (the study as TOML text), ``version``, ``engine``, ``coupling``,
``wall_time`` [s]. Datasets: ``time`` ``(n_instants,)`` [s], ``front_position`` ``(n_instants,)`` [m],
``channels/<name>/samples`` ``(n_samples, n_instants)`` with group attributes ``unit`` and
``description``; for PDEM and MCS also ``points`` ``(n_samples, n_dim)``, ``probabilities``
``(n_samples,)``, ``channels/<name>/mean|std`` and (PDEM) ``pdf`` ``(n_times, n_grid)``,
``pdf_grid``, ``pdf_time``.

:class:`ResultWriter` lets a driver append samples one at a time and resume: a boolean dataset
``done`` ``(n_samples,)`` marks the samples written, so reopening the same file with the same study
gives :meth:`ResultWriter.pending` = the samples still to compute. Every sample is flushed to disk
when written.

Storage at scale: the histories are stored in float32 by default (``precision=64`` keeps
float64), chunked one sample per chunk and compressed with HDF5's standard gzip filter behind the
byte shuffle (readable by any HDF5 tool, MATLAB included). ``keep_samples=K`` stores the histories
of the first ``K`` samples only (``channels/<name>/samples`` is then ``(K, n_instants)``); the
statistics of every sample are accumulated by the caller (:mod:`pdem.streaming`) and written with
:meth:`ResultWriter.store`.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time as _time
import tomllib
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path

import numpy as np

from .filelock import temporary_path
from ..errors import StudyError

logger = logging.getLogger(__name__)

__all__ = ["ResultWriter", "write_run", "read_result", "ResultFileError", "check_result_file",
           "check_resumable", "flatten_study",
           "missing_statistics"]


#: Datasets of at least this many elements besides the histories are compressed as well.
_COMPRESS_FROM = 16384


class ResultFileError(ValueError):
    """A result file cannot be created or resumed (the message says why)."""


def _version() -> str:
    try:
        return metadata.version("trainbridge")
    except metadata.PackageNotFoundError:
        return "unknown"


class ResultWriter:
    """Create or resume an HDF5 result file.

    Parameters
    ----------
    path : str or Path
    study_toml : str
        The study as TOML text (root attribute ``study``); a resumed file must hold the same.
    engine, coupling : str
    time, front_position : ndarray, shape (n_instants,)
    channels : mapping of str to (str, str)
        Channel name → (unit, description).
    n_samples : int
        Number of samples the file will hold (1 for a single run).
    attrs : mapping, optional
        Further root attributes (scalars or strings).
    resume : bool
        Reopen an existing compatible file instead of refusing to overwrite it. With ``False``
        an existing file is replaced.
    precision : {32, 64}
        Bits of the stored histories (float32 by default: seven significant digits, beyond any
        response's accuracy; the statistics are accumulated in float64 before rounding).
    keep_samples : int, optional
        Store the histories of samples ``0 … keep_samples − 1`` only (default: every sample).
    basis : sequence of str, optional
        Further recorded channels whose histories of every sample are stored under
        ``basis/<name>/samples`` (no statistics; the inputs from which the Gaussian paths of
        derived indices are formed); :meth:`write_sample` then needs them too.

    Examples
    --------
    >>> with ResultWriter(path, study_toml=text, engine="cosim", coupling="gauss-seidel",
    ...                   time=t, front_position=x, channels=specs, n_samples=300) as w:
    ...     for i in w.pending():
    ...         w.write_sample(i, engine.run(model.sample(points[i])).channels)
    """

    def __init__(self, path: str | Path, *, study_toml: str, engine: str, coupling: str,
                 time: np.ndarray, front_position: np.ndarray,
                 channels: Mapping[str, tuple[str, str]], n_samples: int = 1,
                 attrs: Mapping[str, object] | None = None, resume: bool = True,
                 precision: int = 32, keep_samples: int | None = None,
                 basis: Sequence[str] = ()):
        import h5py

        if precision not in (32, 64):
            raise ValueError(f"precision must be 32 or 64, got {precision!r}")
        keep = int(n_samples) if keep_samples is None else int(keep_samples)
        if not 0 <= keep <= n_samples:
            raise ValueError(f"keep_samples must lie in [0, {n_samples}], got {keep_samples!r}")
        self.keep_samples = keep

        if int(n_samples) != n_samples or n_samples < 1:
            raise ValueError(f"n_samples must be a positive integer, got {n_samples}")
        time = np.asarray(time, dtype=float)
        front_position = np.asarray(front_position, dtype=float)
        if time.ndim != 1 or front_position.shape != time.shape:
            raise ValueError(f"time and front_position must have one equal shape (n_instants,), "
                             f"got {time.shape} and {front_position.shape}")
        if not channels:
            raise ValueError("channels must name at least one channel")
        self.path = Path(path)
        self.n_samples = int(n_samples)
        self.n_instants = time.size
        self.channels = tuple(channels)
        self.basis = tuple(basis)
        self._t_open = _time.perf_counter()
        if self.path.exists() and resume:
            self._file = h5py.File(self.path, "r+")
            self._check_compatible(study_toml, time, n_samples)
            logger.info("resuming %s: %d of %d samples done", self.path,
                        int(self.done_mask.sum()), self.n_samples)
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = temporary_path(self.path)
        f = self._file = h5py.File(tmp, "w")
        f.attrs["study"] = study_toml
        f.attrs["version"] = _version()
        f.attrs["engine"] = engine
        f.attrs["coupling"] = coupling
        f.attrs["wall_time"] = 0.0
        for key, value in (attrs or {}).items():
            f.attrs[key] = value
        ds = f.create_dataset("time", data=time)
        ds.attrs["unit"] = "s"
        ds = f.create_dataset("front_position", data=front_position)
        ds.attrs["unit"] = "m"
        ds.attrs["description"] = "position of the train front; x = 0 at the first abutment"
        f.create_dataset("done", data=np.zeros(self.n_samples, dtype=bool))
        grp = f.create_group("channels")
        for name, (unit, description) in channels.items():
            g = grp.create_group(name)
            g.attrs["unit"] = unit
            g.attrs["description"] = description
            g.create_dataset("samples", shape=(keep, self.n_instants),
                             dtype="f4" if precision == 32 else "f8", fillvalue=np.nan,
                             chunks=(1, self.n_instants) if keep else None,
                             compression="gzip" if keep else None, shuffle=bool(keep),
                             fletcher32=bool(keep))
        for name in self.basis:
            f.create_dataset(f"basis/{name}/samples", shape=(self.n_samples, self.n_instants),
                             dtype="f4" if precision == 32 else "f8", fillvalue=np.nan,
                             chunks=(1, self.n_instants), compression="gzip", shuffle=True,
                             fletcher32=True)
        f.close()
        os.replace(tmp, self.path)  # the complete skeleton appears at once (filelock.py)
        self._file = h5py.File(self.path, "r+")

    def _check_compatible(self, study_toml, time, n_samples) -> None:
        f = self._file
        problems = []
        if f.attrs.get("study") != study_toml:
            problems.append("it was written for a different study")
        if "time" not in f or f["time"].shape != time.shape or \
                not np.array_equal(f["time"][()], time):
            problems.append("its time grid differs")
        if "done" not in f or f["done"].shape != (n_samples,):
            problems.append(f"it does not hold {n_samples} samples")
        kept = {f[f"channels/{c}/samples"].shape[0] for c in self.channels
                if f"channels/{c}/samples" in f}
        if kept and kept != {self.keep_samples}:
            problems.append(f"it keeps the histories of {sorted(kept)} samples, not "
                            f"{self.keep_samples}")
        missing = [c for c in self.channels if f"channels/{c}/samples" not in f]
        if missing:
            problems.append(f"it lacks channels {missing}")
        lacking = [c for c in self.basis if f"basis/{c}/samples" not in f]
        if lacking:
            problems.append(f"it lacks the basis histories of {lacking} (written by an "
                            "older version)")
        if problems:
            f.close()
            raise ResultFileError(f"cannot resume {self.path}: " + "; ".join(problems)
                                  + " (choose another `out` or delete the file)")

    # -- samples ------------------------------------------------------------------------------

    @property
    def done_mask(self) -> np.ndarray:
        """Which samples are written, shape (n_samples,)."""
        return self._file["done"][()]

    def pending(self) -> list[int]:
        """Indices of the samples not yet written."""
        return [int(i) for i in np.flatnonzero(~self.done_mask)]

    def write_sample(self, index: int, channels: Mapping[str, np.ndarray],
                     mark_done: bool = True) -> None:
        """Write sample ``index`` of every channel and mark it done (flushed to disk).

        Parameters
        ----------
        index : int
            ``0 <= index < n_samples``; beyond ``keep_samples`` the histories are checked but
            not stored.
        channels : mapping of str to ndarray, each shape (n_instants,)
            Must hold every channel of the file.
        mark_done : bool
            Mark it done and flush; ``False`` leaves that to :meth:`mark_done` (a caller that
            checkpoints running statistics marks the samples they include).
        """
        if not (0 <= index < self.n_samples):
            raise IndexError(f"sample index must be in [0, {self.n_samples}), got {index}")
        missing = [c for c in self.channels + self.basis if c not in channels]
        if missing:
            raise KeyError(f"sample {index} lacks channels {missing}")
        for name in self.basis:
            values = np.asarray(channels[name], dtype=float)
            if values.shape != (self.n_instants,):
                raise ValueError(f"basis channel {name}: shape {values.shape}, expected "
                                 f"({self.n_instants},)")
            self._file[f"basis/{name}/samples"][index] = values
        for name in self.channels:
            values = np.asarray(channels[name], dtype=float)
            if values.shape != (self.n_instants,):
                raise ValueError(f"channel {name}: shape {values.shape}, expected "
                                 f"({self.n_instants},)")
            if index < self.keep_samples:
                self._file[f"channels/{name}/samples"][index] = values
        if mark_done:
            self.mark_done([index])

    def mark_done(self, indices: Sequence[int]) -> None:
        """Mark samples done and flush the file."""
        if len(indices):
            done = self._file["done"]
            flags = done[()]
            flags[np.asarray(indices, dtype=int)] = True
            done[...] = flags
        self._file.flush()

    # -- PDEM / MCS extras --------------------------------------------------------------------

    def write_points(self, points: np.ndarray, probabilities: np.ndarray | None = None) -> None:
        """``points`` ``(n_samples, n_dim)`` and ``probabilities`` ``(n_samples,)``."""
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[0] != self.n_samples:
            raise ValueError(f"points must have shape ({self.n_samples}, n_dim), got "
                             f"{points.shape}")
        self._replace("points", points)
        if probabilities is not None:
            p = np.asarray(probabilities, dtype=float)
            if p.shape != (self.n_samples,):
                raise ValueError(f"probabilities must have shape ({self.n_samples},), got "
                                 f"{p.shape}")
            self._replace("probabilities", p)
        self._file.flush()

    def write_statistics(self, name: str, **arrays: np.ndarray) -> None:
        """Datasets under ``channels/<name>/``: ``mean``, ``std``, ``pdf``, ``pdf_grid``, ..."""
        if name not in self._file["channels"]:
            raise KeyError(f"no channel {name} in {self.path}")
        for key, values in arrays.items():
            if key == "samples":
                raise ValueError("write samples with write_sample")
            self._replace(f"channels/{name}/{key}", np.asarray(values))
        self._file.flush()

    def write_array(self, key: str, values: np.ndarray) -> None:
        """A root-level dataset ``key`` (replaced if present), e.g. PEM's ``wavenumbers``."""
        if key in ("time", "front_position", "done", "channels"):
            raise ValueError(f"{key!r} is part of every result file's layout")
        self._replace(key, np.asarray(values))
        self._file.flush()

    def set_attrs(self, path: str = "/", **attrs: object) -> None:
        """Set attributes of the root (default) or of the group or dataset at ``path``."""
        node = self._file[path]
        for key, value in attrs.items():
            node.attrs[key] = value

    def attr(self, key: str, default: object = None, path: str = "/") -> object:
        """An attribute of the root (default) or of the object at ``path``."""
        return self._file[path].attrs.get(key, default)

    def has(self, path: str) -> bool:
        """Whether the file holds a group or dataset at ``path``."""
        return path in self._file

    def read(self, path: str) -> np.ndarray:
        """The whole dataset at ``path`` (e.g. ``channels/<name>/samples``)."""
        return self._file[path][()]

    def flush(self) -> None:
        """Push everything written so far to disk."""
        self._file.flush()

    def store(self, key: str, data: np.ndarray, **attrs: object) -> None:
        """Write the dataset ``key`` (overwritten in place when its shape and type match, so a
        state rewritten at every checkpoint does not grow the file) and its attributes."""
        data = np.asarray(data)
        ds = self._file.get(key)
        if ds is None or ds.shape != data.shape or ds.dtype != data.dtype:
            self._replace(key, data)
            ds = self._file[key]
        else:
            ds[...] = data
        for name, value in attrs.items():
            ds.attrs[name] = value

    def _replace(self, key: str, data: np.ndarray) -> None:
        if key in self._file:
            del self._file[key]
        _create_checked(self._file, key, data)

    def swap_statistics(self, name: str, arrays: Mapping[str, np.ndarray],
                        attrs: Mapping[str, Mapping[str, object]], key: str) -> None:
        """Replace the statistics of channel ``name`` at once, and mark them final.

        The datasets are written into a staging group ``/staging/<name>`` and flushed; then the
        channel's ``statistics_complete`` mark is removed, its old statistics are deleted, the
        staged ones are moved in (HDF5 link moves), and the mark is set to ``key``. A kill at
        any moment leaves either the old final statistics or an unmarked channel, which
        :func:`missing_statistics` reports and a rerun recomputes.

        Parameters
        ----------
        name : str
            Channel name.
        arrays : mapping of str to ndarray
            Dataset path relative to ``channels/<name>/`` (``"mean"``, ``"extreme/pdf"``, ...).
        attrs : mapping of str to mapping
            Relative object path → attributes to set on it after the move.
        key : str
            The settings the statistics were computed with (see :func:`missing_statistics`).
        """
        f = self._file
        if name not in f["channels"]:
            raise KeyError(f"no channel {name} in {self.path}")
        stage = f"staging/{name}"
        if stage in f:
            del f[stage]
        for rel, values in arrays.items():
            if rel == "samples":
                raise ValueError("write samples with write_sample")
            _create_checked(f, f"{stage}/{rel}", np.asarray(values))
        f.flush()
        channel = f[f"channels/{name}"]
        if "statistics_complete" in channel.attrs:
            del channel.attrs["statistics_complete"]
        f.attrs["statistics_complete"] = False
        f.flush()
        for rel in list(channel):
            if rel not in ("samples", "running"):  # running: the streaming state (resume)
                del channel[rel]
        for rel in list(f[stage]):
            f.move(f"{stage}/{rel}", f"channels/{name}/{rel}")
        del f[stage]
        if not len(f["staging"]):
            del f["staging"]
        for rel, values in attrs.items():
            node = channel[rel] if rel else channel
            for attr, value in values.items():
                node.attrs[attr] = value
        channel.attrs["sha256"] = channel_digest(channel)
        channel.attrs["statistics_complete"] = key
        f.flush()

    def seal(self, name: str) -> None:
        """Record the checksum of channel ``name`` (attribute ``sha256``, :func:`channel_digest`)."""
        channel = self._file[f"channels/{name}"]
        channel.attrs["sha256"] = channel_digest(channel)

    # -- closing ------------------------------------------------------------------------------

    def close(self) -> None:
        """Add this session's wall time to the ``wall_time`` attribute and close."""
        if self._file.id.valid:
            self._file.attrs["wall_time"] = float(self._file.attrs.get("wall_time", 0.0)) + (
                _time.perf_counter() - self._t_open)
            self._file.close()

    def __enter__(self) -> "ResultWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _create_checked(parent, key: str, data: np.ndarray):
    """A dataset with a Fletcher-32 checksum per chunk, so that damage is found on reading;
    large ones (densities, histograms: mostly zeros) are stored compressed too."""
    data = np.asarray(data)
    if data.ndim == 0 or data.size == 0:
        return parent.create_dataset(key, data=data)
    big = data.size >= _COMPRESS_FROM
    return parent.create_dataset(key, data=data, fletcher32=True,
                                 compression="gzip" if big else None, shuffle=big)


def channel_digest(group) -> str:
    """sha256 over every dataset of a channel group (names and bytes, in sorted order).

    Written as the group's ``sha256`` attribute when the channel is final, and checked by
    :func:`check_result_file`: a damaged block of data (even one whose per-chunk Fletcher-32
    checksum was zeroed with it) is found before the file is used.
    """
    import h5py

    digest = hashlib.sha256()
    names: list[str] = []
    group.visit(names.append)
    for name in sorted(names):
        node = group[name]
        if isinstance(node, h5py.Dataset):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(node[()]).tobytes())
    return digest.hexdigest()


def missing_statistics(f) -> list[str]:
    """Channels of an open stochastic result file whose statistics are not final.

    A channel's statistics are final when its attribute ``statistics_complete`` equals the root
    attribute ``statistics_settings`` (the settings of the last statistics phase, as JSON); the
    root attribute ``statistics_complete`` is true when every channel's are.

    Parameters
    ----------
    f : h5py.File

    Returns
    -------
    list of str
        The channel names still to be computed (empty: all final).
    """
    want = f.attrs.get("statistics_settings")
    return [name for name in f["channels"]
            if want is None or f[f"channels/{name}"].attrs.get("statistics_complete") != want]


def _walk_datasets(group, path: Path, setting: str) -> None:
    import h5py

    for key in group:
        try:
            node = group[key]
            if not isinstance(node, h5py.Group):
                node[()]
        except (OSError, KeyError, RuntimeError, ValueError) as exc:
            raise ResultFileError(f"{setting} {path} is damaged: {group.name.rstrip('/')}/{key} "
                                  f"cannot be read ({exc}); recompute it (rerun the command "
                                  "that wrote it with `overwrite`)") from None
        if isinstance(node, h5py.Group):
            _walk_datasets(node, path, setting)


def check_result_file(path: str | Path, setting: str = "FILE", *,
                      statistics: bool = False, deep: bool = True) -> dict:
    """Refuse a missing, non-HDF5, truncated, damaged or foreign file before it is used.

    Parameters
    ----------
    path : str or Path
        The file.
    setting : str
        The argument that named it, for the messages.
    statistics : bool
        Also require final statistics of every channel (PDEM and MCS files).
    deep : bool
        Read every dataset, so that a damaged block (checksums, broken metadata) is found now.

    Returns
    -------
    dict
        The root attributes.

    Raises
    ------
    ResultFileError
        Naming the file and what is wrong with it.
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"{setting} {path} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        text = str(exc)
        why = ("truncated: it is shorter than its header says" if "truncated" in text
               else "not an HDF5 file" if "signature" in text else text)
        raise ResultFileError(f"{setting} {path} is not a trainbridge result file ({why})") \
            from None
    with f:
        lacks = [k for k in ("time", "front_position", "channels") if k not in f]
        lacks += [f"attribute {a}" for a in ("study", "version") if a not in f.attrs]
        if lacks:
            raise ResultFileError(f"{setting} {path} is not a trainbridge result file (it lacks "
                                  f"{', '.join(lacks)})")
        if deep:
            _walk_datasets(f, path, setting)
            for name in f["channels"]:
                stored = f[f"channels/{name}"].attrs.get("sha256")
                if stored is not None and stored != channel_digest(f[f"channels/{name}"]):
                    raise ResultFileError(
                        f"{setting} {path} is damaged: channels/{name} does not match the "
                        "checksum written with it; recompute it (rerun the command that wrote "
                        "it with `overwrite`)")
        attrs = dict(f.attrs)
        if statistics and "method" in f.attrs:
            missing = missing_statistics(f)
            if missing:
                raise ResultFileError(
                    f"{setting} {path} has incomplete statistics: {', '.join(missing)} "
                    "(a run was stopped during its statistics phase, or never reached it); "
                    "rerun the same pdem/mcs command to finish them")
    return attrs


def flatten_study(data: Mapping, prefix: str = "") -> dict[str, object]:
    """A nested study dict as ``{"train.speed_kmh": 240.0, ...}`` (dotted keys)."""
    out: dict[str, object] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_study(value, name + "."))
        else:
            out[name] = value
    return out


def check_resumable(path: Path, study_toml: str, meta: Mapping[str, object],
                    points: np.ndarray) -> None:
    """Refuse to resume a PDEM/MCS file written for other settings, naming what differs: the
    study (key by key), the run's attributes ``meta`` and the representative points. The
    writer's own check (:meth:`ResultWriter._check_compatible`: time grid, sample count, kept
    histories, channels) follows when the file is opened for writing.

    Raises
    ------
    ResultFileError
    """
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ResultFileError(f"cannot resume {path}: not a readable HDF5 file ({exc}); use "
                              "`overwrite` or another `out`") from None
    with f:
        if "study" not in f.attrs or "channels" not in f or "done" not in f:
            raise ResultFileError(f"cannot resume {path}: not a trainbridge result file (it "
                                  "lacks the study, channels or done markers); use `overwrite` "
                                  "to replace it, or another `out`")
        problems = []
        text = f.attrs.get("study")
        if text is not None and text != study_toml:
            try:
                old = flatten_study(tomllib.loads(str(text)))
            except tomllib.TOMLDecodeError:
                old = {}
            new = flatten_study(tomllib.loads(study_toml))
            keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            shown = ", ".join(f"{k} = {old.get(k)!r} in the file, {new.get(k)!r} now"
                              for k in keys[:6])
            problems.append(f"the study differs ({shown or 'its text'})")
        for key, value in meta.items():
            stored = f.attrs.get(key)
            if key == "fmus":  # provenance, not a setting: the FMUs may have been rebuilt
                if stored is not None and str(stored) != str(value):
                    logger.warning("%s was started with other FMUs (%s); this session runs %s",
                                   path, stored, value)
                continue
            if stored is not None and str(stored) != str(value):
                problems.append(f"{key} = {stored!r} in the file, {value!r} now")
        if "points" in f and not problems:
            stored = f["points"][()]
            if stored.shape != points.shape or not np.array_equal(stored, points):
                problems.append("its representative points differ")
    if problems:
        raise ResultFileError(f"cannot resume {path}: " + "; ".join(problems)
                              + " (rerun with `overwrite` to replace it, or choose another `out`)")


def check_replaceable(path: Path, overwrite: bool, command: str = "run",
                      replaceable: tuple = ()) -> None:
    """Refuse to replace anything but a single-run result (or a file of a method in
    ``replaceable``) without ``overwrite``; ``command`` names the command in the message."""
    if overwrite or not path.exists():
        return
    import h5py

    try:
        with h5py.File(path, "r") as f:
            method = f.attrs.get("method")
            ours = "study" in f.attrs and "channels" in f
    except OSError:
        raise StudyError("out", f"{path} exists and is not a trainbridge result file; "
                                  "pass `overwrite` to replace it, or choose another `out`") \
            from None
    if method is not None and method not in replaceable:
        raise StudyError("out", f"{path} holds a {str(method).upper()} study; `{command}` "
                                  "would replace it: pass `overwrite` to do so, or choose "
                                  "another `out`")
    if not ours:
        raise StudyError("out", f"{path} exists and is not a trainbridge result file; "
                                  "pass `overwrite` to replace it, or choose another `out`")


def write_run(path: str | Path, result, study_toml: str,
              attrs: Mapping[str, object] | None = None) -> Path:
    """Write one :class:`~orchestrator.engines.result.RunResult` (``n_samples = 1``), replacing the file.

    The whole file is written under a temporary name in the same folder and renamed into place
    (:mod:`orchestrator.io.filelock`), so a reader never sees it half written. The root
    ``wall_time`` is the run's own wall time; ``attrs`` are further root attributes.
    A single run is stored in float64 (it is one history per channel; the float32 default is
    for studies of many samples).
    """
    path = Path(path)
    tmp = temporary_path(path)
    extra = {k: v for k, v in result.meta.items()
             if k not in ("engine", "coupling") and isinstance(v, (int, float, str))}
    extra.update(attrs or {})
    writer = ResultWriter(tmp, study_toml=study_toml, engine=result.meta.get("engine", ""),
                          coupling=result.meta.get("coupling", ""), time=result.time,
                          front_position=result.front_position,
                          channels={c: (result.units[c], result.descriptions[c])
                                    for c in result.channels},
                          n_samples=1, resume=False, precision=64, attrs=extra)
    try:
        writer.write_sample(0, result.channels)
        for name in writer.channels:
            writer.seal(name)
        writer._t_open = _time.perf_counter() - result.wall_time
    finally:
        writer.close()
    os.replace(tmp, path)
    return path


def read_result(path: str | Path, channels: Sequence[str] | None = None) -> dict:
    """Read a result file into memory.

    Returns
    -------
    dict
        ``attrs`` (root attributes), ``time``, ``front_position``, ``channels`` (name → samples
        ``(n_samples, n_instants)``), ``units``, ``descriptions``, ``done`` ``(n_samples,)``.
    """
    import h5py

    with h5py.File(path, "r") as f:
        names = list(f["channels"]) if channels is None else list(channels)
        return {
            "attrs": dict(f.attrs),
            "time": f["time"][()],
            "front_position": f["front_position"][()],
            "channels": {n: f[f"channels/{n}/samples"][()] for n in names},
            "units": {n: str(f[f"channels/{n}"].attrs["unit"]) for n in names},
            "descriptions": {n: str(f[f"channels/{n}"].attrs["description"]) for n in names},
            "done": f["done"][()] if "done" in f else np.ones(1, dtype=bool),
        }
