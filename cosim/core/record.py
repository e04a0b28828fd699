"""Results on disk: one HDF5 file per run, written incrementally, and ``load_run`` to read it back.

File layout (``format = "cosim-run"``, ``format_version = 1``; every dataset carries ``columns``,
``units`` and ``description`` attributes, so the file explains itself to h5py/HDFView users):

==================  ==================  ====================================================
dataset             shape               content
==================  ==================  ====================================================
``t``               (n,)                simulated time of the row (s), as passed by the loop
``activities``      (n, n_units)        unit activities (A, S_A, S_P, S_PA, M, CE, CI, α, ...)
``weights``         (m, P)              plastic weights, named ``weight_names``, one row every
                                        ``weights_every`` blocks (default: as the other rows)
``weights_t``       (m,)                simulated time of each weights row (s)
``plant``           (n, n_signals)      plant outputs (hand_x, hand_y, q_*, qd_*, muscle signals)
``target_xy``       (n, 2)              hand target of the current presentation (m)
``sp``              (n, 6)              the desired S_P pattern of the current presentation
``presentations``   (m,) compound       index, phase, t_start, t_end, target_x, target_y, target_id
``unit``, ``weight``, ``signal``, ``xy``, ``sp_unit``, ``presentation``: coordinates (below)
==================  ==================  ====================================================

Dimension scales: ``t`` and ``weights_t`` are HDF5 dimension scales attached to axis 0 of the
data sets they time; axis 1 of ``activities``, ``weights``, ``plant``, ``target_xy`` and ``sp``
has a scale holding its column names (``unit``, ``weight``, ``signal``, ``xy``, ``sp_unit``), and
``presentations`` has ``presentation`` (the index of each). netCDF-4 tools read these as named
dimensions with coordinates: ``xarray.open_dataset(path, engine="h5netcdf")`` (docs/cosim.md).

Reading: :func:`load_run` is lazy: it reads ``t``, the presentations and the names, and each
data set when it is first used (``run.unit("M3")`` one column, ``run.activities`` all of it).
A writer given ``keep`` also holds those columns in memory as it writes them:
:meth:`RunWriter.kept_run` is the same rows as a ``Run`` without reading the file back
(``cosim run``'s summary and figures).

Root attributes: ``meta_json`` (the run's ``meta`` dict as JSON: configuration name and TOML
text, seed, package versions, protocol, rest-pose arm geometry, ...), ``block_dt``,
``sample_every``, ``row_dt`` (= ``sample_every * block_dt``), ``weights_every``,
``weight_row_dt``, and, updated at every flush, ``rows_flushed``, ``weight_rows_flushed``,
``blocks_flushed``, ``presentations_flushed`` and ``closed``. Version 1 files (weights sampled
with the other rows, no ``weights_t``) are still read.

Sampling rate: one call of :meth:`RunWriter.append_block` records one exchange block (``block_dt``,
10 ms; the closed loop's :meth:`RunWriter.append_blocks` records up to 500 at once, handing over only
the rows kept); one row in every ``sample_every`` blocks is kept (blocks 0, N, 2N, ...), so the
row period is ``sample_every * block_dt`` (default 1 × 10 ms = 10 ms; the original analyses
sampled every 5 ms, notes §4). The plastic weights have their own period, ``weights_every`` blocks
(``cosim run``: the protocol's ``[record] weights_every_s``, 500 ms): they change over seconds,
and at every 10 ms they were 85 % of a full run's file.

Crash safety: rows are copied into preallocated in-memory buffers; HDF5 is touched only when a
buffer fills or on :meth:`RunWriter.flush`, and each such write ends with an HDF5 file flush. A
process killed between two writes (SIGKILL, OOM) therefore leaves a consistent file holding every
row and presentation up to the last write; ``load_run`` reads it. A kill *during* a write is not
guaranteed safe (HDF5 without SWMR is not journaled), although 140 SIGKILLs at random moments of a
writer that never stops writing all left readable files holding a consistent prefix of the rows.
Flushing does not fsync, so an operating-system crash may lose more.

Storage type: ``t`` and ``weights_t`` are float64; the other data sets are float32 by default
(``dtype``), which halves file size and recording time. Size of a full 1,120 s run of
configuration 1: 309 MB with its 582 weights every 10 ms, 75 MB every 100 ms, 54 MB every 500 ms,
34 MB at ``cosim run``'s defaults (500 ms and gzip level 1 with shuffle on every data set, the
protocol's ``[record] compression``, applied when the run is complete: see ``RunWriter``):
activities 33 -> 22 MB, plant 11 -> 8 MB, weights 5 -> 4 MB,
the piecewise-constant ``sp``, ``target_xy`` and ``t`` to almost nothing.
"""
from __future__ import annotations

import contextlib
import difflib
import errno
import json
import os
import sys
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

from .jsonsafe import json_default

FORMAT_NAME = "cosim-run"
FORMAT_VERSION = 2     # 2: weights sampled on their own (weights_t, weights_every)
PHASES = ("train", "center", "target")
# HDF5 1.8 file format: readable by every HDF5 >= 1.8, allows attributes > 64 KiB (long config
# text), and has no "file open for writing" flag, so a killed writer's file opens without h5clear.
_LIBVER = ("v108", "v108")
_PRESENTATION_DTYPE = np.dtype([
    ("index", "<i8"), ("phase", "S8"), ("t_start", "<f8"), ("t_end", "<f8"),
    ("target_x", "<f8"), ("target_y", "<f8"), ("target_id", "<i8"),
])
_SP_NAMES = [f"S_P{i}" for i in range(6)]
# free bytes a writer leaves for the checkpoint (~1 MB, two kept) and the file's metadata
SPACE_RESERVE = 4_000_000
# the dimension of each data set's columns: its name (a data set of the column names, attached to
# the data set's axis 1 as an HDF5 dimension scale) and what it lists
_COLUMN_DIMS = {
    "activities": ("unit", "unit names, the columns of activities"),
    "weights": ("weight", "plastic weight names 'pre->post', the columns of weights"),
    "plant": ("signal", "plant output names, the columns of plant"),
    "target_xy": ("xy", "the columns of target_xy"),
    "sp": ("sp_unit", "S_P unit names, the columns of sp"),
}


class RunFileError(ValueError):
    """A results file is missing, unreadable or not a cosim run file; the message says which."""


class RunWriter:
    """Incremental writer of one run's results (HDF5). Use as a context manager.

    Parameters
    ----------
    path : where the ``.h5`` file is created (an existing file is overwritten).
    meta : JSON-serialisable dict stored with the data (config name and TOML text, seed, versions,
        protocol parameters, rest-pose arm geometry ``{"shoulder", "elbow", "hand", "muscles"}``,
        which Fig. 3 reads from the key "geometry"). numpy scalars and arrays and paths are
        accepted and come back as Python numbers, lists and strings.
    unit_names, weight_names, plant_signal_names : column names of ``activities``, ``weights`` and
        ``plant``; they fix the row widths.
    sample_every : keep one row every ``sample_every`` blocks (row period ``sample_every*block_dt``).
    block_dt : duration of one exchange block (s); with ``sample_every`` it sets the row period.
    chunk_rows : rows per HDF5 chunk (fewer in the chunks of wide data sets, so a chunk stays within
        256 KiB: HDF5's chunk cache holds 1 MiB) and per in-memory chunk of the weights.
    buffer_rows : rows held in memory before they are written (one write per data set; a full
        buffer is written and flushed). The default, 2000, is the protocol's 20 s between flushes:
        each flush is then one write per data set (four of 500 rows cost 2.3x the time).
    background : full buffers are written by a thread of the writer's own, beside the caller
        (who goes on filling the other buffer); ``flush`` and ``close`` wait for it. False: every
        write in the caller's thread.
    dtype : storage type of activities, weights, plant, target_xy and sp (``t`` is always float64).
        float32 (default; relative resolution 6e-8, far below the model's noise) halves the file
        (a full run with its weights at the 10 ms rows: 309 MB instead of ~620 MB) and the recording time;
        pass "float64" for bit-exact copies of the loop's arrays.
    compression : HDF5 filter (with shuffle) for every data set (``None``, ``"gzip"`` or ``"lzf"``),
        or a mapping from data set names (``t``, ``weights_t``, ``activities``, ``weights``,
        ``plant``, ``target_xy``, ``sp``) to those; ``compression_level`` is gzip's level (default 4).
        Applied once the run is complete (:meth:`close` rewrites the file with them, or
        :meth:`pack` after ``close(pack=False)``; while it runs the file is unfiltered, so a kill
        never leaves chunks that do not decompress).
        Off by default here; ``cosim run`` takes the protocol's ``[record] compression`` (gzip
        level 1). A full run with weights every 500 ms: 54 MB unfiltered, 34 MB with gzip level 1
        (about 1 s more wall time on this 2-core machine, packing), 38 MB with lzf
        (tools outside h5py need a plugin to read it); the activities' noise leaves float32
        mantissas that no lossless filter shrinks much (33 MB -> 22 MB).
    keep : columns also kept in memory as they are written, for :meth:`kept_run`: a mapping from
        ``activities`` and ``plant`` to column names (unit and plant signal names), and from
        ``target_xy`` and ``sp`` to None (all their columns); ``t`` and the presentations are
        kept with them. ``cosim run`` keeps what its summary and figures read (the hand, the
        target, a few units: ~10 MB for a full run), so it does not read the file back.
    """

    def __init__(self, path, *, meta: dict, unit_names: list[str], weight_names: list[str],
                 plant_signal_names: list[str], sample_every: int = 1, block_dt: float = 0.01,
                 chunk_rows: int = 500, dtype="float32", compression: str | dict | None = None,
                 weights_every: int | None = None, compression_level: int | None = None,
                 keep: dict[str, list[str] | None] | None = None, buffer_rows: int = 2000,
                 background: bool = True):
        if not isinstance(sample_every, (int, np.integer)) or sample_every < 1:
            raise ValueError(f"sample_every must be an integer >= 1, got {sample_every!r}")
        weights_every = sample_every if weights_every is None else weights_every
        if not isinstance(weights_every, (int, np.integer)) or weights_every < 1:
            raise ValueError(f"weights_every must be an integer >= 1, got {weights_every!r}")
        if not (isinstance(block_dt, (int, float)) and np.isfinite(block_dt) and block_dt > 0):
            raise ValueError(f"block_dt must be a finite number > 0 (s), got {block_dt!r}")
        for name, value in (("chunk_rows", chunk_rows), ("buffer_rows", buffer_rows)):
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self._filters = _filters(compression, compression_level)
        self.unit_names = _check_names("unit_names", unit_names)
        self.weight_names = _check_names("weight_names", weight_names)
        self.plant_signal_names = _check_names("plant_signal_names", plant_signal_names)
        try:
            meta_json = json.dumps(meta, default=json_default)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"meta must be JSON-serialisable: {exc}") from None
        self.path = Path(path)
        self.sample_every = int(sample_every)
        self.weights_every = int(weights_every)
        self.block_dt = float(block_dt)
        self.chunk_rows = int(chunk_rows)
        self.buffer_rows = int(buffer_rows)
        self.background = bool(background)
        dtype = np.dtype(dtype)

        widths = self._widths()
        self._allocate(dtype, blocks=0, rows=0, presentations=0, weight_rows=0)
        self._meta_json = meta_json
        self._keep_columns(keep)

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = h5py.File(self.path, "w", libver=_LIBVER)
        try:
            self._create_layout(self._file, meta_json, widths, dtype)
            self._file.flush()
            level = _gzip_level(self._filters)
            if level is not None:   # the packed copy, written as the run goes
                self._copy = _PackedCopy(self.path, level)
                self._create_layout(self._copy.file, meta_json, widths, dtype, self._filters)
        except BaseException:
            self._file.close()
            if self._copy is not None:
                self._copy.discard()
            raise

    def _widths(self) -> dict[str, int]:
        """Width of each data set sampled every ``sample_every`` blocks (not the weights)."""
        return {"activities": len(self.unit_names), "plant": len(self.plant_signal_names),
                "target_xy": 2, "sp": 6}

    def _allocate(self, dtype, *, blocks: int, rows: int, presentations: int,
                  weight_rows: int) -> None:
        """The in-memory chunks and counters of a writer that has ``rows`` rows and
        ``weight_rows`` weight rows on disk."""
        # Two preallocated buffers per data set: append_block only copies into one while the
        # writing thread may still be writing the other (_write_pending)
        def buffers():
            rows = {"t": np.empty(self.buffer_rows, dtype=np.float64)}
            for name, width in self._widths().items():
                rows[name] = np.empty((self.buffer_rows, width), dtype=dtype)
            return rows, {"weights_t": np.empty(self.chunk_rows, dtype=np.float64),
                          "weights": np.empty((self.chunk_rows, len(self.weight_names)), dtype=dtype)}

        self._buffers, self._weight_buffers = buffers()
        self._spare_buffers = buffers()
        self._io = None       # the writing thread (a one-worker executor), started when first needed
        self._job = None      # the write it is doing, if any
        self._copy = None     # the packed copy written as the run goes (_PackedCopy), if any
        self._pending_rows = 0
        self._pending_weight_rows = 0
        self._pending_presentations: list[tuple] = []
        self._blocks = blocks
        self._rows_written = rows
        self._weight_rows_written = weight_rows
        self._presentations_written = presentations
        self._closed = False
        self._failed = None         # the ResultsWriteError of a failed write (_fail)
        self._abandoned = False     # its HDF5 files left open, unused (_abandon)
        self._pack_due = False      # set by close: the file is complete and awaits pack()

    @classmethod
    def reopen(cls, path, *, rows: int, blocks: int, presentations: int, weight_rows: int,
               chunk_rows: int = 500, buffer_rows: int = 2000, background: bool = True) -> RunWriter:
        """Continue writing an existing run file as it stood after ``rows`` rows, ``blocks``
        blocks, ``presentations`` presentations and ``weight_rows`` weight rows (a
        checkpoint's :meth:`counts`): anything the file
        holds beyond them (written after that checkpoint, before a kill) is cut off, so the
        continued file equals one written without interruption. Layout, names, sampling and
        storage type come from the file."""
        path = Path(path)
        self = cls.__new__(cls)
        self.path = path
        self.chunk_rows = int(chunk_rows)
        self.buffer_rows = int(buffer_rows)
        self.background = bool(background)
        try:
            f = h5py.File(path, "r+", libver=_LIBVER)
        except OSError as exc:
            raise RunFileError(f"cannot reopen {path} to continue it: {exc}") from None
        try:
            if f.attrs.get("format") != FORMAT_NAME or f.attrs["format_version"] != FORMAT_VERSION:
                raise RunFileError(f"{path} is not a {FORMAT_NAME} file of version {FORMAT_VERSION}")
            have = (int(f.attrs["rows_flushed"]), int(f.attrs["blocks_flushed"]),
                    int(f.attrs["presentations_flushed"]), int(f.attrs["weight_rows_flushed"]))
            wanted = (rows, blocks, presentations, weight_rows)
            if any(h < w for h, w in zip(have, wanted)):
                raise RunFileError(f"{path} holds {have} rows, blocks, presentations and weight "
                                   f"rows, fewer than the {wanted} to continue from")
            self.sample_every = int(f.attrs["sample_every"])
            self.weights_every = int(f.attrs["weights_every"])
            self.block_dt = float(f.attrs["block_dt"])
            self._filters = json.loads(f.attrs.get("filters_json", "{}"))
            self.unit_names = [str(s) for s in f["activities"].attrs["columns"]]
            self.weight_names = [str(s) for s in f["weights"].attrs["columns"]]
            self.plant_signal_names = [str(s) for s in f["plant"].attrs["columns"]]
            dtype = f["activities"].dtype
            for name in ("t", *self._widths()):
                f[name].resize(rows, axis=0)
            for name in ("weights_t", "weights"):
                f[name].resize(weight_rows, axis=0)
            f["presentations"].resize(presentations, axis=0)
            if "presentation" in f:
                f["presentation"].resize(presentations, axis=0)
            f.attrs.update(rows_flushed=rows, blocks_flushed=blocks, weight_rows_flushed=weight_rows,
                           presentations_flushed=presentations, closed=False)
            if "error" in f.attrs:
                del f.attrs["error"]
            f.flush()
        except BaseException:
            f.close()
            raise
        self._file = f
        self._allocate(dtype, blocks=blocks, rows=rows, presentations=presentations,
                       weight_rows=weight_rows)
        self._kept = None    # the rows before the reopening are on disk only: no kept_run
        return self

    def _keep_columns(self, keep) -> None:
        """Column indices of each data set in ``keep`` (see the class docstring) and the empty
        lists of the kept rows."""
        self._kept = None
        if not keep:
            return
        names = {"activities": self.unit_names, "plant": self.plant_signal_names}
        self._keep = {}
        for name, columns in keep.items():
            if name in names:
                index = {n: i for i, n in enumerate(names[name])}
                what = "unit" if name == "activities" else "plant signal"
                self._keep[name] = (list(columns),
                                    np.array([_lookup(index, c, what) for c in columns], dtype=np.intp))
            elif name in ("target_xy", "sp") and columns is None:
                self._keep[name] = None
            else:
                raise ValueError(f"keep: {name!r} -> {columns!r}; keep names column lists of "
                                 "activities and plant, and None for target_xy and sp")
        self._kept = {"t": [], **{name: [] for name in self._keep}, "presentations": []}
        self._kept_blocks = 0

    def _create_layout(self, f, meta_json, widths, dtype, filters=None):
        """The data sets, scales and attributes of an empty file ``f``, with ``filters`` (h5py
        filter arguments per data set; none in the file a run writes, see :meth:`_pack`)."""
        filters = filters or {}
        f.attrs.update({
            "format": FORMAT_NAME, "format_version": FORMAT_VERSION, "meta_json": meta_json,
            "block_dt": self.block_dt, "sample_every": self.sample_every,
            "row_dt": self.sample_every * self.block_dt,
            "weights_every": self.weights_every, "weight_row_dt": self.weights_every * self.block_dt,
            "rows_flushed": 0, "blocks_flushed": 0, "presentations_flushed": 0,
            "weight_rows_flushed": 0, "closed": False,
            "filters_json": json.dumps(self._filters),   # applied when the run is complete
            "description": "Results of one co-simulation run; load with cosim.core.record.load_run(path).",
        })
        columns = {"activities": self.unit_names, "weights": self.weight_names,
                   "plant": self.plant_signal_names, "target_xy": ["x", "y"], "sp": _SP_NAMES}
        descriptions = {
            "activities": ("unit activities (firing rates, dimensionless)", "1"),
            "weights": ("plastic synaptic weights, 'pre->post'", "1"),
            "plant": ("plant outputs; see the column names for the quantities", "SI"),
            "target_xy": ("hand target of the current presentation", "m"),
            "sp": ("desired S_P pattern of the current presentation", "1"),
        }
        t = f.create_dataset("t", shape=(0,), maxshape=(None,), chunks=(self.chunk_rows,),
                             dtype=np.float64, **filters.get("t", {}))
        t.attrs.update(units="s", columns=_string_array(["t"]),
                       description="simulated time of each row (as passed to append_block)")
        wt = f.create_dataset("weights_t", shape=(0,), maxshape=(None,), chunks=(self.chunk_rows,),
                              dtype=np.float64, **filters.get("weights_t", {}))
        wt.attrs.update(units="s", columns=_string_array(["t"]),
                        description="simulated time of each weights row (every weights_every "
                                    "blocks)")
        # HDF5 dimension scales (netCDF-4 dimensions: xarray/h5netcdf, netCDF tools, HDFView):
        # the time axes and, for the columns, their names as coordinates
        t.make_scale("t")
        wt.make_scale("weights_t")
        scales = {"t": t, "weights_t": wt}
        for name, (dim, text) in _COLUMN_DIMS.items():
            scale = f.create_dataset(dim, data=_string_array(columns[name]))
            scale.attrs.update(description=text, units="-")
            scale.make_scale(dim)
            scales[dim] = scale
        for name, width in {**widths, "weights": len(self.weight_names)}.items():
            # A zero-width fixed axis cannot be chunked; let it be resizable instead.
            maxshape = (None, width) if width > 0 else (None, None)
            ds = f.create_dataset(name, shape=(0, width), maxshape=maxshape,
                                  chunks=(_chunk_rows(self.chunk_rows, width, dtype), max(width, 1)),
                                  dtype=dtype,
                                  **filters.get(name, {}))
            text, units = descriptions[name]
            ds.attrs.update(description=text, units=units, columns=_string_array(columns[name]))
            ds.dims[0].attach_scale(scales["weights_t" if name == "weights" else "t"])
            ds.dims[1].attach_scale(scales[_COLUMN_DIMS[name][0]])
        pres = f.create_dataset("presentations", shape=(0,), maxshape=(None,), chunks=(64,),
                                dtype=_PRESENTATION_DTYPE)
        pres.attrs.update(description="one record per presentation; a row belongs to a "
                          "presentation when t_start <= t < t_end",
                          units="index, -, s, s, m, m, - (target_id: -1 training, -2 center)")
        index = f.create_dataset("presentation", shape=(0,), maxshape=(None,), chunks=(64,),
                                 dtype=np.int64)
        index.attrs.update(description="index of each presentation (the presentations' field "
                                       "'index')", units="-")
        index.make_scale("presentation")
        pres.dims[0].attach_scale(index)

    # -- hot path -------------------------------------------------------------------------------
    def append_block(self, t: float, activities, weights, plant, target_xy, sp) -> None:
        """Record one exchange block (kept if it is one of every ``sample_every`` blocks).

        Copies into the in-memory chunk; the HDF5 write happens only when the chunk is full.
        """
        if self._closed:
            raise RuntimeError(f"RunWriter for {self.path} is closed; cannot append")
        block = self._blocks
        self._blocks = block + 1
        keep_row = not block % self.sample_every
        keep_weights = not block % self.weights_every
        if not (keep_row or keep_weights):
            return
        if block == 0:
            self._check_row_shapes(activities, weights, plant, target_xy, sp)
        row, weight_row = self._pending_rows, self._pending_weight_rows
        b = self._buffers
        try:
            if keep_row:
                b["t"][row] = t
                b["activities"][row] = activities
                b["plant"][row] = plant
                b["target_xy"][row] = target_xy
                b["sp"][row] = sp
            if keep_weights:
                self._weight_buffers["weights_t"][weight_row] = t
                self._weight_buffers["weights"][weight_row] = weights
        except (ValueError, TypeError) as exc:
            self._blocks = block  # leave the writer as it was
            raise ValueError(f"append_block at t = {t}: a row does not match the declared widths "
                             f"({exc})") from None
        self._pending_rows = row + keep_row
        self._pending_weight_rows = weight_row + keep_weights
        if self._pending_rows == self.buffer_rows or self._pending_weight_rows == self.chunk_rows:
            self._write_pending()

    def due(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Which of the next ``n`` blocks this writer keeps: the offsets (0 .. n-1) of the rows
        (every ``sample_every`` blocks) and of the weight rows (every ``weights_every``)."""
        offsets = np.arange(n)
        return (offsets[(self._blocks + offsets) % self.sample_every == 0],
                offsets[(self._blocks + offsets) % self.weights_every == 0])

    @property
    def blocks(self) -> int:
        """Blocks recorded so far (each one, kept or not)."""
        return self._blocks

    def append_blocks(self, t, activities, weights, plant, target_xy, sp) -> None:
        """Record ``len(t)`` consecutive exchange blocks at once, given only the rows kept
        (:meth:`due`; the closed loop's compiled chunks copy no others): ``t`` (n,) the time of
        every block; ``activities`` and ``plant`` one row per kept block and ``weights`` one row
        per block whose weights are kept, in order; ``target_xy`` and ``sp`` the same for all.
        The same file as one :meth:`append_block` per block."""
        if self._closed:
            raise RuntimeError(f"RunWriter for {self.path} is closed; cannot append")
        n = len(t)
        if n == 0:
            return
        rows, weight_rows = self.due(n)
        if not (len(activities) == len(plant) == rows.size and len(weights) == weight_rows.size):
            raise ValueError(f"append_blocks: {n} blocks keep {rows.size} rows and {weight_rows.size} "
                             f"weight rows; got {len(activities)} activities, {len(plant)} plant and "
                             f"{len(weights)} weights rows")
        first = self._blocks
        if first == 0:
            self._check_row_shapes(activities[0], weights[0], plant[0], target_xy, sp)
        start, r, wr = 0, 0, 0
        while start < n:
            # up to the block that fills a buffer (then written, as append_block does) or the last
            end = n
            space, weight_space = self.buffer_rows - self._pending_rows, self.chunk_rows - self._pending_weight_rows
            if rows.size - r >= space:
                end = min(end, int(rows[r + space - 1]) + 1)
            if weight_rows.size - wr >= weight_space:
                end = min(end, int(weight_rows[wr + weight_space - 1]) + 1)
            take = int(np.searchsorted(rows[r:], end))
            weight_take = int(np.searchsorted(weight_rows[wr:], end))
            at, b = self._pending_rows, self._buffers
            b["t"][at:at + take] = t[rows[r:r + take]]
            b["activities"][at:at + take] = activities[r:r + take]
            b["plant"][at:at + take] = plant[r:r + take]
            b["target_xy"][at:at + take] = target_xy
            b["sp"][at:at + take] = sp
            at, wb = self._pending_weight_rows, self._weight_buffers
            wb["weights_t"][at:at + weight_take] = t[weight_rows[wr:wr + weight_take]]
            wb["weights"][at:at + weight_take] = weights[wr:wr + weight_take]
            self._pending_rows += take
            self._pending_weight_rows += weight_take
            r, wr, start = r + take, wr + weight_take, end
            self._blocks = first + end
            if self._pending_rows == self.buffer_rows or self._pending_weight_rows == self.chunk_rows:
                self._write_pending()

    def _check_row_shapes(self, activities, weights, plant, target_xy, sp):
        expected = {"activities": len(self.unit_names), "weights": len(self.weight_names),
                    "plant": len(self.plant_signal_names), "target_xy": 2, "sp": 6}
        given = {"activities": activities, "weights": weights, "plant": plant,
                 "target_xy": target_xy, "sp": sp}
        for name, width in expected.items():
            shape = np.shape(given[name])
            if shape != (width,):
                raise ValueError(f"append_block: {name} has shape {shape}, expected ({width},) "
                                 f"from the names given to RunWriter")

    # -- presentations, flushing ----------------------------------------------------------------
    def add_presentation(self, *, index: int, phase: str, t_start: float, t_end: float,
                         target_xy, target_id: int) -> None:
        """Append one presentation (an S_P target held from ``t_start`` to ``t_end``) to the table.

        ``phase`` is ``"train"``, ``"center"`` or ``"target"``; it reaches the file at the next
        chunk write or flush.
        """
        if self._closed:
            raise RuntimeError(f"RunWriter for {self.path} is closed; cannot add a presentation")
        if phase not in PHASES:
            raise ValueError(f"presentation {index}: phase must be one of {PHASES}, got {phase!r}")
        if not (np.isfinite(t_start) and np.isfinite(t_end) and t_end >= t_start):
            raise ValueError(f"presentation {index}: need finite t_start <= t_end, "
                             f"got {t_start!r}, {t_end!r}")
        if np.shape(target_xy) != (2,):
            raise ValueError(f"presentation {index}: target_xy must be (x, y), got {target_xy!r}")
        self._pending_presentations.append(
            (int(index), phase.encode(), float(t_start), float(t_end),
             float(target_xy[0]), float(target_xy[1]), int(target_id)))

    def flush(self) -> None:
        """Write the pending rows and presentations and flush the file: all of it survives a kill."""
        if self._closed:
            raise RuntimeError(f"RunWriter for {self.path} is closed; cannot flush")
        self._write_pending(wait=True)

    def _append_rows(self, buffers: dict, written: int, n_new: int) -> None:
        """Append the first ``n_new`` rows of each buffer to its dataset; the new row count.

        Through h5py's low-level write of a hyperslab: the same bytes as
        ``ds[written:written + n_new] = buf[:n_new]`` without h5py's selection machinery (a full
        run's writes: 0.69 -> 0.5 s of CPU). The data sets are opened at each write: handles kept
        open saved 0.1 s more a run but raised its peak memory by 20 MB."""
        if n_new:
            for name, buf in buffers.items():
                ds = self._file[name]
                ds.resize(written + n_new, axis=0)
                shape = (n_new, *buf.shape[1:])
                if 0 in shape:        # a data set without columns: nothing to write
                    continue
                space = ds.id.get_space()
                space.select_hyperslab((written,) + (0,) * (buf.ndim - 1), shape)
                ds.id.write(h5py.h5s.create_simple(shape), space, np.ascontiguousarray(buf[:n_new]))

    def _write_pending(self, *, wait: bool = False) -> None:
        """Write the pending rows and presentations: in the writing thread, one write at a time
        (``wait=False``, a full buffer: the simulation goes on meanwhile; the compiled loop runs
        without the GIL), or here, the file flushed when this returns (``wait``). The next buffer
        is the other one; the counters count what was handed over."""
        if self._kept is not None:
            self._keep_pending()
        self._wait()   # the previous write: its buffers are filled next
        self._check_space()
        records = (np.array(self._pending_presentations, dtype=_PRESENTATION_DTYPE)
                   if self._pending_presentations else None)
        job = (self._buffers, self._rows_written, self._pending_rows, self._weight_buffers,
               self._weight_rows_written, self._pending_weight_rows, records,
               self._presentations_written, self._blocks)
        self._rows_written += self._pending_rows
        self._weight_rows_written += self._pending_weight_rows
        self._presentations_written += 0 if records is None else len(records)
        self._pending_rows = self._pending_weight_rows = 0
        self._pending_presentations = []
        (self._buffers, self._weight_buffers), self._spare_buffers = (
            self._spare_buffers, (self._buffers, self._weight_buffers))
        if wait or not self.background:
            self._write(*job)
        else:
            if self._io is None:
                self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="RunWriter")
            self._job = self._io.submit(self._write, *job)

    def _write(self, *job) -> None:
        """:meth:`_write_job`; a failure of the file system (disk full, quota, I/O error) leaves
        the writer failed (:meth:`_fail`): it touches the file no more and raises
        ``cosim.core.checkpoint.ResultsWriteError`` naming the file."""
        if self._failed is not None:
            raise self._failed
        try:
            self._write_job(*job)
        except (OSError, RuntimeError) as error:
            raise self._fail(error) from None

    def _check_space(self) -> None:
        """Fail before writing when the disk cannot take the pending rows: an HDF5 write that runs
        out of space leaves the library in a state whose next call may crash the process, so the
        writer stops while the file is still whole. It wants twice the pending bytes (the packed
        copy writes them too) plus :data:`SPACE_RESERVE` for the checkpoint and the metadata."""
        from .checkpoint import free_bytes

        pending = (sum(b[:self._pending_rows].nbytes for b in self._buffers.values())
                   + sum(b[:self._pending_weight_rows].nbytes for b in self._weight_buffers.values()))
        if not pending and not self._pending_presentations:
            return
        free = free_bytes(self.path)
        if free is not None and free < 2 * pending + SPACE_RESERVE:
            raise self._fail(OSError(errno.ENOSPC, "No space left on device (the next write "
                                     f"needs {2 * pending + SPACE_RESERVE} bytes)"))

    def _fail(self, error: BaseException):
        """Mark the writer failed by ``error`` and free what it can: the packed copy (the disk is
        likely full; it frees the space for the checkpoint and the file's last metadata)."""
        from .checkpoint import ResultsWriteError, write_failure

        if self._failed is None:
            self._failed = (error if isinstance(error, ResultsWriteError)
                            else write_failure(self.path, error))
            if not isinstance(error, OSError) or "HDF5" in str(error) or "write failed" in str(error):
                # HDF5 failed inside: closing its files may crash; they are left open, unused
                self._abandoned = True
                _abandon(self._file)
                if self._copy is not None:
                    _abandon(self._copy.file)
                    self._copy.path.unlink(missing_ok=True)
                    self._copy = None
            elif self._copy is not None:
                with contextlib.suppress(Exception):
                    self._copy.discard()
                self._copy = None
        return self._failed

    def _write_job(self, buffers, rows_at, n_rows, weight_buffers, weight_rows_at, n_weight_rows,
                   records, presentations_at, blocks) -> None:
        """Append rows, weight rows and presentations at the given offsets, then the counters
        (the ``*_flushed`` attributes) and flush the file."""
        f = self._file
        self._append_rows(buffers, rows_at, n_rows)
        self._append_rows(weight_buffers, weight_rows_at, n_weight_rows)
        if self._copy is not None:
            for rows, n in ((buffers, n_rows), (weight_buffers, n_weight_rows)):
                for name, buf in rows.items():
                    self._copy.add(name, buf[:n])
        if records is not None:
            for name, values in (("presentations", records), ("presentation", records["index"])):
                if name in f:   # files written before the dimension scales have no "presentation"
                    ds = f[name]
                    ds.resize(presentations_at + len(records), axis=0)
                    ds[presentations_at:] = values
        f.attrs["rows_flushed"] = rows_at + n_rows
        f.attrs["weight_rows_flushed"] = weight_rows_at + n_weight_rows
        f.attrs["blocks_flushed"] = blocks
        f.attrs["presentations_flushed"] = presentations_at + (0 if records is None else len(records))
        f.flush()

    def _wait(self) -> None:
        """Until the writing thread's write is done; raises its error, if it had one."""
        job, self._job = self._job, None
        if job is not None:
            job.result()
        if self._failed is not None:
            raise self._failed

    def _stop_writing_thread(self) -> None:
        if self._io is not None:
            self._io.shutdown(wait=True)
            self._io = None

    def _keep_pending(self) -> None:
        """Copy the kept columns of the pending rows, and the pending presentations, to memory
        (called as they are written: what is kept is what the file holds)."""
        n = self._pending_rows
        kept = self._kept
        if n:
            kept["t"].append(self._buffers["t"][:n].copy())
            for name, columns in self._keep.items():
                rows = self._buffers[name][:n]
                kept[name].append(rows.copy() if columns is None else rows[:, columns[1]])
        kept["presentations"].extend(self._pending_presentations)
        self._kept_blocks = self._blocks

    def kept_run(self) -> Run | None:
        """The rows written so far as a :class:`Run` holding only the ``keep`` columns (the same
        values ``load_run`` reads from the file: ``summarize`` and ``make_figures`` take either),
        or None for a writer without ``keep`` or one continuing a file (:meth:`reopen`), whose
        earlier rows are on disk only."""
        kept = self._kept
        if kept is None:
            return None
        empty = {"t": np.empty(0)}
        for name, columns in self._keep.items():
            rows = self._buffers[name]
            empty[name] = rows[:0] if columns is None else rows[:0, columns[1]]
        arrays = {}
        for name in empty:
            if len(kept[name]) > 1:
                kept[name] = [np.concatenate(kept[name])]    # joined once, not copied per call
            arrays[name] = kept[name][0] if kept[name] else empty[name]
        records = np.array(kept["presentations"], dtype=_PRESENTATION_DTYPE)
        return Run(meta=json.loads(self._meta_json), **arrays, weights_t=np.empty(0),
                   unit_names=self._keep["activities"][0] if "activities" in self._keep else (),
                   plant_signal_names=self._keep["plant"][0] if "plant" in self._keep else (),
                   presentations=_presentation_dicts(records), block_dt=self.block_dt,
                   sample_every=self.sample_every, weights_every=self.weights_every,
                   blocks=self._kept_blocks, closed=self._closed, path=self.path)

    def close(self, *, pack: bool = True) -> None:
        """Write what is pending, mark the file complete and close it (idempotent); then, with
        ``pack``, :meth:`pack` it. ``pack=False`` leaves the packing to the caller (``cosim run``
        packs while its figures are drawn)."""
        if self._closed:
            return
        try:
            if self._failed is not None:    # a failed write: the file is left as it stands,
                raise self._failed          # its "closed" attribute False (incomplete)
            self._write_pending(wait=True)
            try:
                self._file.attrs["closed"] = True
                self._pack_due = bool(self._filters) and "error" not in self._file.attrs
                self._file.flush()
            except (OSError, RuntimeError) as error:
                raise self._fail(error) from None
        finally:
            self._closed = True
            with contextlib.suppress(Exception):    # raised already, where it failed
                self._stop_writing_thread()
            if self._failed is None:
                self._file.close()
            elif not self._abandoned:
                with contextlib.suppress(Exception):
                    self._file.close()
            if self._copy is not None and not self._pack_due:   # a failed run stays unfiltered
                self._copy.discard()
                self._copy = None
        if pack:
            self.pack()

    def pack(self) -> None:
        """Rewrite the closed file with the filters (:meth:`_pack`), when filters were asked for
        and the run ended without an error; once (later calls do nothing)."""
        if not self._closed:
            raise RuntimeError(f"RunWriter for {self.path} is open; close it before packing")
        if self._pack_due:
            self._pack_due = False
            from .checkpoint import format_bytes, free_bytes

            copy, self._copy = self._copy, None
            try:
                if copy is not None:
                    copy.finish(self.path)
                else:   # a reopened (resumed) file, or filters the copy does not write
                    needed, free = self.path.stat().st_size, free_bytes(self.path)
                    if free is not None and free < needed:   # the packed copy may be as large
                        raise OSError(28, f"needs up to {format_bytes(needed)}, "
                                          f"{format_bytes(free)} free")
                    self._pack()
            except (OSError, RuntimeError) as error:
                # the complete, unfiltered file stays as it is: a result, only larger
                if copy is not None:
                    with contextlib.suppress(Exception):
                        copy.discard()
                self.path.with_name(self.path.name + ".packing").unlink(missing_ok=True)
                print(f"cosim: {self.path} left uncompressed (packing failed: "
                      f"{' '.join(str(error).split())[:120]}); it is complete", file=sys.stderr)

    def _pack(self) -> None:
        """Rewrite the complete file with the filters: same layout, names, scales and attributes.

        The filters are applied only here, never while the run writes: rewriting a compressed
        chunk moves it in the file, and a kill between that and the next metadata flush left a
        file whose older chunks no longer decompress (resume failed with "filter returned
        failure during read"). Written beside the file, then renamed over it (atomic): a kill
        while packing leaves the complete, unfiltered file.
        """
        packing = self.path.with_name(self.path.name + ".packing")
        packing.unlink(missing_ok=True)
        with h5py.File(self.path, "r") as src:
            dtype = src["activities"].dtype
            with h5py.File(packing, "w", libver=_LIBVER) as dst:
                self._create_layout(dst, src.attrs["meta_json"], self._widths(), dtype, self._filters)
                _copy_rows(src, dst, _FILTERED)
                _copy_rows(src, dst, ("presentations", "presentation"))
                dst.attrs.update(dict(src.attrs))
        packing.replace(self.path)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc is None:
            self.close()
            return False
        # the run failed: the file keeps what was flushed, marked with the error, never closed
        # as complete; a write that fails now too is not the error to report
        with contextlib.suppress(Exception):
            if not self._closed and self._failed is None:
                try:
                    self._wait()
                finally:   # even when the writing thread failed too
                    if self._failed is None:
                        self._file.attrs["error"] = f"{exc_type.__name__}: {exc}"
        with contextlib.suppress(Exception):
            self.close(pack=False)
        return False

    def counts(self) -> dict[str, int]:
        """Rows, blocks and presentations on disk (all of them right after :meth:`flush`): what
        :meth:`reopen` continues from."""
        return {"rows": self._rows_written, "blocks": self._blocks,
                "presentations": self._presentations_written,
                "weight_rows": self._weight_rows_written}

    @property
    def rows(self) -> int:
        """Rows recorded so far (written or pending)."""
        return self._rows_written + self._pending_rows


class Run:
    """One run loaded back from disk (see the module docstring for the meaning of each array).

    Lazy: :func:`load_run` reads the attributes, ``t``, ``weights_t``, the column names and the
    presentations; a data set (``activities``, ``weights``, ``plant``, ``target_xy``, ``sp``) is
    read from ``path`` when first used and kept, and :meth:`unit`, :meth:`signal` and
    :meth:`weight` read just their column while the whole data set has not been read. So a
    summary that needs the hand reads the plant signals only, and a figure the columns it draws.
    The rows are those flushed when the run was loaded (a writer continuing the file later adds
    none of its rows here). :meth:`RunWriter.kept_run` gives a Run of the same rows held in
    memory, with only the columns the writer kept (``keep``).
    """

    _DATASETS = ("activities", "weights", "plant", "target_xy", "sp")

    def __init__(self, meta: dict, t: np.ndarray, activities=None, weights=None, plant=None,
                 target_xy=None, sp=None, unit_names=(), weight_names=(), plant_signal_names=(),
                 presentations=(), block_dt: float = 0.01, sample_every: int = 1,
                 weights_t: np.ndarray | None = None, weights_every: int | None = None,
                 blocks: int = 0, closed: bool = True, error: str | None = None,
                 path: Path | None = None, *, rows: dict | None = None):
        self.meta = meta
        self.t = t
        self.unit_names = list(unit_names)
        self.weight_names = list(weight_names)
        self.plant_signal_names = list(plant_signal_names)
        self.presentations = list(presentations)
        self.block_dt = block_dt
        self.sample_every = sample_every
        self.weights_t = t if weights_t is None else weights_t
        self.weights_every = sample_every if weights_every is None else weights_every
        self.blocks = blocks
        self.closed = closed
        self.error = error
        self.path = path
        given = dict(activities=activities, weights=weights, plant=plant, target_xy=target_xy, sp=sp)
        # rows of each data set on disk (lazy ones); given arrays are used as they are
        self._rows = dict(rows or {})
        self._arrays = {name: np.asarray(value) for name, value in given.items() if value is not None}
        for name in self._DATASETS:
            if name not in self._arrays and name not in self._rows:
                n = self.weights_t.size if name == "weights" else self.t.size
                self._arrays[name] = np.zeros((n, 0), np.float32)   # nothing recorded
        self._columns: dict[str, dict[int, np.ndarray]] = {name: {} for name in self._DATASETS}
        self._unit_index = {n: i for i, n in enumerate(self.unit_names)}
        self._signal_index = {n: i for i, n in enumerate(self.plant_signal_names)}
        self._weight_index = {n: i for i, n in enumerate(self.weight_names)}

    def __repr__(self) -> str:
        loaded = [name for name in self._DATASETS if name in self._arrays]
        return (f"Run(path={self.path!r}, rows={self.t.size}, config={self.meta.get('config')!r}, "
                f"seed={self.meta.get('seed')!r}, loaded={loaded})")

    # --- reading on demand ------------------------------------------------------------------------
    def _open(self):
        try:
            return h5py.File(self.path, "r")
        except OSError as exc:
            raise RunFileError(f"cannot read {self.path} again for the data of this run: {exc}") from None

    @contextlib.contextmanager
    def _damaged(self, name: str):
        """A read that fails inside the file (a truncated or overwritten file) as one line."""
        try:
            yield
        except (OSError, KeyError) as exc:
            raise RunFileError(f"{self.path} is damaged: its data set {name!r} does not read back "
                               f"({' '.join(str(exc).split())[:100]}); run it again") from None

    def _dataset(self, name: str) -> np.ndarray:
        array = self._arrays.get(name)
        if array is None:
            with self._open() as f, self._damaged(name):
                array = f[name][:self._rows[name]]
            self._arrays[name] = array
            self._columns[name].clear()
        return array

    def _column(self, name: str, index: int) -> np.ndarray:
        array = self._arrays.get(name)
        if array is not None:
            return array[:, index]
        column = self._columns[name].get(index)
        if column is None:
            with self._open() as f, self._damaged(name):
                ds = f[name]
                if ds.compression is not None:
                    # A column of a filtered data set decompresses every chunk: read them once.
                    array = self._arrays[name] = ds[:self._rows[name]]
                    self._columns[name].clear()
                    return array[:, index]
                column = ds[:self._rows[name], index]
            self._columns[name][index] = column
        return column

    def loaded(self) -> list[str]:
        """The data sets read into memory so far."""
        return [name for name in self._DATASETS if name in self._arrays]

    activities = property(lambda self: self._dataset("activities"),
                          doc="unit activities (n, n_units), read on first use")
    weights = property(lambda self: self._dataset("weights"),
                       doc="plastic weights (m, P) at ``weights_t``, read on first use")
    plant = property(lambda self: self._dataset("plant"),
                     doc="plant outputs (n, n_signals), read on first use")
    target_xy = property(lambda self: self._dataset("target_xy"),
                         doc="hand target of each row (n, 2), read on first use")
    sp = property(lambda self: self._dataset("sp"),
                  doc="desired S_P pattern of each row (n, 6), read on first use")

    # --- views ------------------------------------------------------------------------------------
    @property
    def row_dt(self) -> float:
        """Row period (s): ``sample_every * block_dt``."""
        return self.sample_every * self.block_dt

    @property
    def simulated_s(self) -> float:
        """Simulated time covered by the file: blocks appended up to the last flush × block_dt."""
        return self.blocks * self.block_dt

    def has_unit(self, name: str) -> bool:
        return name in self._unit_index

    def unit(self, name: str) -> np.ndarray:
        """Activity of unit ``name`` (e.g. ``"S_A0"``, ``"M7"``, ``"CE0"``) over time, shape (n,)."""
        return self._column("activities", _lookup(self._unit_index, name, "unit"))

    def signal(self, name: str) -> np.ndarray:
        """Plant output ``name`` (e.g. ``"hand_x"``, ``"q_elbow"``, ``"tension_3"``), shape (n,)."""
        return self._column("plant", _lookup(self._signal_index, name, "plant signal"))

    def weight(self, name: str) -> np.ndarray:
        """Plastic weight ``name`` (``"pre->post"``) at the times ``weights_t``, shape (m,)."""
        return self._column("weights", _lookup(self._weight_index, name, "weight"))

    @property
    def hand(self) -> np.ndarray:
        """Hand position (m), shape (n, 2): the plant signals hand_x, hand_y."""
        return np.column_stack([self.signal("hand_x"), self.signal("hand_y")])


RUN_DATASETS = Run._DATASETS


def load_run(path, datasets=()) -> Run:
    """Load a run file written by :class:`RunWriter`, complete or cut short by a crash.

    Lazy (see :class:`Run`): ``t``, the presentations, the column names and the attributes are
    read now, each data set of :data:`RUN_DATASETS` when it is first used (``run.unit("M3")``
    reads one column). ``datasets`` names data sets to read right away.

    Only flushed rows and presentations are returned (``rows_flushed``); ``run.closed`` says
    whether the writer finished normally and ``run.error`` holds the exception that ended it, if any.

    Example::

        run = load_run("results/spinal_seed1/run.h5")
        run.meta["seed"], run.row_dt, run.presentations[0]["phase"]
        run.unit("S_A0"), run.signal("q_elbow"), run.hand      # (n,), (n,), (n, 2)
    """
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"no run file at {path}")
    unknown = sorted(set(datasets) - set(RUN_DATASETS))
    if unknown:
        raise ValueError(f"unknown run datasets {unknown}; known: {list(RUN_DATASETS)}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise RunFileError(f"cannot open {path} as HDF5 (is a writer still holding it, or was it "
                           f"killed while writing?): {exc}") from None
    with f:
        if f.attrs.get("format") != FORMAT_NAME:
            raise RunFileError(f"{path} is not a {FORMAT_NAME} file "
                               f"(format attribute: {f.attrs.get('format')!r})")
        version = int(f.attrs["format_version"])
        if version > FORMAT_VERSION:
            raise RunFileError(f"{path} has format_version {version}; this code reads up to "
                               f"{FORMAT_VERSION}")
        n = int(f.attrs["rows_flushed"])
        m = int(f.attrs["presentations_flushed"])
        # version 1 sampled the weights with the other data sets
        n_weights = int(f.attrs["weight_rows_flushed"]) if version >= 2 else n
        rows = {name: n_weights if name == "weights" else n for name in RUN_DATASETS}
        arrays = {name: f[name][:rows[name]] for name in datasets}
        t = f["t"][:n]
        weights_t = f["weights_t"][:n_weights] if version >= 2 else t
        weights_every = int(f.attrs["weights_every"]) if version >= 2 else int(f.attrs["sample_every"])
        names = {name: [str(s) for s in f[name].attrs["columns"]]
                 for name in ("activities", "weights", "plant")}
        presentations = _presentation_dicts(f["presentations"][:m])
        error = f.attrs.get("error")
        return Run(meta=json.loads(f.attrs["meta_json"]), t=t, **arrays, weights_t=weights_t,
                   unit_names=names["activities"], weight_names=names["weights"],
                   plant_signal_names=names["plant"], presentations=presentations,
                   block_dt=float(f.attrs["block_dt"]), sample_every=int(f.attrs["sample_every"]),
                   weights_every=weights_every,
                   blocks=int(f.attrs["blocks_flushed"]), closed=bool(f.attrs["closed"]),
                   error=None if error is None else str(error), path=path, rows=rows)


def _presentation_dicts(records: np.ndarray) -> list[dict]:
    """The presentation records (``_PRESENTATION_DTYPE``) as the dicts of ``Run.presentations``."""
    return [
        {"index": int(r["index"]), "phase": r["phase"].decode(), "t_start": float(r["t_start"]),
         "t_end": float(r["t_end"]), "target_xy": (float(r["target_x"]), float(r["target_y"])),
         "target_id": int(r["target_id"])}
        for r in records]


def _chunk_rows(rows: int, width: int, dtype) -> int:
    """Rows per HDF5 chunk: ``rows``, fewer where a chunk would outgrow HDF5's 1 MiB chunk cache
    (the weights: a chunk not in the cache is read back, and with a filter decompressed and
    compressed again, at every write into it)."""
    return max(1, min(rows, _CHUNK_BYTES // max(1, width * np.dtype(dtype).itemsize)))


_CHUNK_BYTES = 256 * 1024
_FILTERED = ("t", "weights_t", "activities", "weights", "plant", "target_xy", "sp")


def _filters(compression, level) -> dict[str, dict]:
    """h5py filter arguments per data set from ``compression``: None, "gzip" or "lzf" for all, or
    a mapping of data set names to those (names left out: none); shuffle goes with each."""
    per_name = compression if isinstance(compression, dict) else dict.fromkeys(_FILTERED, compression)
    unknown = sorted(set(per_name) - set(_FILTERED))
    if unknown:
        raise ValueError(f"compression names unknown data sets {unknown}; known: {list(_FILTERED)}")
    filters = {}
    for name, kind in per_name.items():
        if kind not in (None, "gzip", "lzf"):
            raise ValueError(f"compression must be None, 'gzip' or 'lzf', got {kind!r}")
        if kind is not None:
            filters[name] = {"compression": kind, "shuffle": True}
            if kind == "gzip" and level is not None:
                filters[name]["compression_opts"] = int(level)
    return filters


def _copy_rows(src, dst, names) -> None:
    """Copy the rows of the data sets ``names`` that ``src`` holds into ``dst``'s, resized to fit
    (files written before the dimension scales have no "presentation")."""
    for name in names:
        if name in src:
            dst[name].resize(src[name].shape[0], axis=0)
            dst[name][...] = src[name][...]


def _gzip_level(filters: dict) -> int | None:
    """gzip's level when every data set has gzip and shuffle at one level (what ``_PackedCopy``
    writes), else None."""
    if set(filters) != set(_FILTERED) or any(f["compression"] != "gzip" for f in filters.values()):
        return None
    levels = {f.get("compression_opts", 4) for f in filters.values()}   # 4: h5py's default
    return levels.pop() if len(levels) == 1 else None


class _PackedCopy:
    """The packed copy of a run file, written as the run goes by ``RunWriter``'s writing thread:
    each full HDF5 chunk is shuffled and deflated here as HDF5's shuffle and deflate filters do it
    (zlib releases the GIL, so on a second core beside the simulation) and stored as it is
    (H5Dwrite_chunk). :meth:`finish` stores the last partial chunks, copies the presentations and
    attributes of the complete file and renames the copy over it: the file ``RunWriter._pack``
    would write, without its 0.8 s at the end of a full trial. The file the run writes is never
    filtered (see ``RunWriter._pack``); a copy left by a kill is ``<file>.packing``."""

    def __init__(self, path: Path, level: int):
        self.path = path.with_name(path.name + ".packing")
        self.level = int(level)
        self.path.unlink(missing_ok=True)
        self.file = h5py.File(self.path, "w", libver=_LIBVER)
        self.rest: dict[str, np.ndarray] = {}     # rows not yet filling a chunk
        self.stored: dict[str, int] = {}          # full chunks stored

    def add(self, name: str, rows: np.ndarray) -> None:
        """Append ``rows`` (in the data set's type) to data set ``name``; full chunks are stored."""
        ds = self.file[name]
        rest = self.rest.get(name)
        if rest is not None and len(rest):
            rows = np.concatenate([rest, rows])
        c = ds.chunks[0]
        full = len(rows) // c
        first = self.stored.get(name, 0)
        for k in range(full):
            self._store(ds, first + k, rows[k * c:(k + 1) * c])
        self.stored[name] = first + full
        self.rest[name] = rows[full * c:].copy()

    def _store(self, ds, index: int, rows: np.ndarray) -> None:
        """Chunk ``index`` of ``ds`` from ``rows`` (fewer than a chunk: the edge chunk, padded)."""
        if 0 in ds.shape[1:]:   # a data set without columns holds no chunks
            return
        c = ds.chunks[0]
        if ds.shape[0] < min((index + 1) * c, index * c + len(rows)):
            ds.resize((index + 1) * c, axis=0)
        block = np.zeros((c, *ds.shape[1:]), dtype=ds.dtype)
        block[:len(rows)] = rows
        shuffled = block.view(np.uint8).reshape(-1, block.dtype.itemsize).T.tobytes()
        ds.id.write_direct_chunk((index * c,) + (0,) * (block.ndim - 1),
                                 zlib.compress(shuffled, self.level))

    def finish(self, complete: Path) -> None:
        """Complete the copy from the closed run file ``complete`` and rename it over that file."""
        with h5py.File(complete, "r") as src:
            for name in _FILTERED:
                ds, n = self.file[name], src[name].shape[0]
                rest = self.rest.get(name, np.empty(0))
                if self.stored.get(name, 0) * ds.chunks[0] + len(rest) != n:
                    raise RunFileError(f"{self.path}: {name} does not hold the {n} rows of {complete}")
                ds.resize(n, axis=0)
                if len(rest):
                    self._store(ds, self.stored.get(name, 0), rest)
            _copy_rows(src, self.file, ("presentations", "presentation"))
            self.file.attrs.update(dict(src.attrs))
        self.file.close()
        self.path.replace(complete)

    def discard(self) -> None:
        try:
            self.file.close()
        finally:   # even when closing fails (a full disk): the space is given back
            self.path.unlink(missing_ok=True)


_ABANDONED: list = []


def _abandon(file) -> None:
    """Leave an HDF5 file that failed a write open and untouched for the rest of the process
    (closing it, or letting it be collected, may crash inside HDF5): referenced here, its file
    descriptor closed so that no later flush can write half a block."""
    _ABANDONED.append(file)
    with contextlib.suppress(Exception):
        os.close(file.id.get_vfd_handle())


def _check_names(what: str, names) -> list[str]:
    names = [str(n) for n in names]
    if len(set(names)) != len(names):
        dupes = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{what} must be unique; repeated: {dupes}")
    return names


def _string_array(names):
    return np.array(names, dtype=h5py.string_dtype())


def _lookup(index: dict, name: str, what: str) -> int:
    try:
        return index[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(index), n=3)
        hint = f"; did you mean {close}?" if close else ""
        raise KeyError(f"no {what} named {name!r} in this run{hint}") from None
