"""Reading a .rrd back with Rerun's own reader: every entity's rows, the file's ids, the stored blueprint's views.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> from jawgauge.rerun_writer import RunLog
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run.rrd"
>>> with RunLog(out) as log:
...     _ = log.log_series("drive/current", [0.0, 0.001], [0.1, 0.2])
>>> read_rrd(out)["drive/current"].rows
2
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .io import InputError
from .rerun_paths import FRAME, TIME

__all__ = ["EntityData", "read_rrd", "rrd_info", "read_blueprint_views"]


@dataclass(frozen=True)
class EntityData:
    """Everything one entity holds in an .rrd, rows in the order they were logged.

    ``time_s`` is NaN and ``frame`` −1 for rows without that timeline; ``frame``
    is None when no row has it. ``columns`` maps a component (``"Scalars:scalars"``,
    ``"EncodedImage:blob"``, ``"Points2D:positions"``, ...) to one value per row;
    ``static`` holds the static components (e.g. ``"SeriesLines:names"``).
    ``timelines`` maps every other timeline the entity is on (``"camera_time"``)
    to one value per row: seconds (NaN where a row has none) for a duration
    timeline, else integers (−1 where none).
    """

    path: str
    rows: int
    time_s: np.ndarray | None
    frame: np.ndarray | None
    columns: dict = field(default_factory=dict)
    static: dict = field(default_factory=dict)
    timelines: dict = field(default_factory=dict)

    @property
    def scalars(self) -> np.ndarray:
        """The ``Scalars`` column as (rows,) or (rows, n_series)."""
        rows = self.columns.get("Scalars:scalars")
        if rows is None:
            raise KeyError(f"{self.path} holds no scalars")
        if not rows:
            return np.zeros(0)
        widths = {len(r) for r in rows}
        if len(widths) != 1:
            raise ValueError(f"{self.path}: rows hold different numbers of scalars {sorted(widths)}")
        arr = np.stack(rows)
        return arr[:, 0] if arr.shape[1] == 1 else arr


def _open_reader(path):
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such .rrd file", "pass the path of a recording a jawgauge step wrote (its rrd) or Rerun wrote")
    try:
        with warnings.catch_warnings():  # a file without footer is still readable by stream(); say nothing
            warnings.simplefilter("ignore")
            reader = RrdReader(path)
            reader.recordings()
    except (RuntimeError, ValueError, OSError) as exc:
        raise InputError(path, f"not a readable Rerun recording ({exc})", "pass a complete .rrd file written by Rerun 0.41") from exc
    return reader


def _row_values(col) -> list:
    """One Python/NumPy value per row of a component column (a list array)."""
    import pyarrow as pa

    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    n = len(col)
    item = col.type.value_type
    if col.null_count == 0:
        offsets = col.offsets.to_numpy()
        offsets = offsets - offsets[0]
        flat = col.flatten()
        if pa.types.is_integer(item) or pa.types.is_floating(item) or pa.types.is_boolean(item):
            vals = flat.to_numpy(zero_copy_only=False)
            return np.split(vals, offsets[1:-1]) if n else []
        if pa.types.is_fixed_size_list(item) and pa.types.is_floating(item.value_type):
            vals = flat.flatten().to_numpy(zero_copy_only=False).reshape(-1, item.list_size)
            return np.split(vals, offsets[1:-1]) if n else []
        if pa.types.is_list(item) and pa.types.is_uint8(item.value_type) and flat.null_count == 0:  # blobs
            inner = flat.offsets.to_numpy()
            data = flat.flatten().to_numpy(zero_copy_only=False).tobytes()
            base = inner[0]
            blobs = [data[a - base : b - base] for a, b in zip(inner[:-1], inner[1:])]
            return [blobs[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
        if pa.types.is_list(item) and pa.types.is_fixed_size_list(item.value_type) and flat.null_count == 0:  # strips
            inner = flat.offsets.to_numpy()
            inner = inner - inner[0]
            size = item.value_type.list_size
            pts = flat.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, size)
            strips = np.split(pts, inner[1:-1]) if len(flat) else []
            return [strips[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
    return col.to_pylist()


def _index_values(col) -> np.ndarray:
    import pyarrow as pa

    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    return col.cast(pa.int64()).to_numpy(zero_copy_only=False)


def _other_index(col, typ) -> np.ndarray:
    """A timeline's values: seconds for a duration (or timestamp) timeline, else int64."""
    import pyarrow as pa

    values = _index_values(col)
    return values / 1e9 if pa.types.is_duration(typ) or pa.types.is_timestamp(typ) else values


def read_rrd(path) -> dict[str, EntityData]:
    """Read a recording back with Rerun's own reader (``rerun.chunk.RrdReader``).

    Returns entity path (without the leading ``/``) → :class:`EntityData`;
    Rerun's internal ``__properties`` entity is left out.

    Examples
    --------
    >>> # data = read_rrd("run.rrd"); data["jaw/angle"].time_s, data["jaw/angle"].scalars
    """
    reader = _open_reader(path)
    parts: dict[str, list] = {}
    statics: dict[str, dict] = {}
    for chunk in reader.stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__"):
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        comps = [n for n in names if ":" in n]
        if chunk.is_static:
            st = statics.setdefault(entity, {})
            for n in comps:
                st[n] = _row_values(batch.column(n))[-1]
            parts.setdefault(entity, [])
            continue
        ids = batch.column("rerun.controls.RowId")  # TUIDs: (nanoseconds, counter), increasing in logging order
        rowid = np.frombuffer(ids.buffers()[1], dtype=">u8")[2 * ids.offset : 2 * (ids.offset + len(ids))].reshape(-1, 2)
        t = _index_values(batch.column(TIME)) / 1e9 if TIME in names else np.full(batch.num_rows, np.nan)
        fr = _index_values(batch.column(FRAME)) if FRAME in names else None
        cols = {n: _row_values(batch.column(n)) for n in comps}
        others = {f.name: _other_index(batch.column(f.name), f.type) for f in batch.schema
                  if f.name not in (TIME, FRAME) and (f.metadata or {}).get(b"rerun:kind") == b"index"}
        parts.setdefault(entity, []).append((rowid, t, fr, cols, batch.num_rows, others))
    out: dict[str, EntityData] = {}
    for entity, pieces in parts.items():
        if not pieces:
            out[entity] = EntityData(entity, 0, None, None, {}, statics.get(entity, {}))
            continue
        rowid = np.concatenate([p[0] for p in pieces])
        order = np.lexsort((rowid[:, 1], rowid[:, 0]))
        t = np.concatenate([p[1] for p in pieces])[order]
        has_frame = any(p[2] is not None for p in pieces)
        frame = (
            np.concatenate([p[2] if p[2] is not None else np.full(p[4], -1, np.int64) for p in pieces])[order]
            if has_frame
            else None
        )
        timelines = {}
        for name in sorted({n for p in pieces for n in p[5]}):
            vals = [p[5].get(name) for p in pieces]
            dtype = next(v.dtype for v in vals if v is not None)
            missing = np.nan if dtype.kind == "f" else -1
            timelines[name] = np.concatenate([v if v is not None else np.full(p[4], missing, dtype) for v, p in zip(vals, pieces)])[order]
        cols: dict[str, list] = {}
        comp_names = sorted({n for p in pieces for n in p[3]})
        for n in comp_names:
            rows: list = []
            for p in pieces:
                rows.extend(p[3].get(n, [None] * p[4]))
            cols[n] = [rows[i] for i in order]
        out[entity] = EntityData(entity, int(rowid.shape[0]), t, frame, cols, statics.get(entity, {}), timelines)
    return out


def rrd_info(path) -> dict:
    """Stores in an .rrd: application and recording ids, recording name, blueprint count."""
    reader = _open_reader(path)
    recs = reader.recordings()
    bps = reader.blueprints()
    name = None
    for chunk in reader.stream().filter(content="/__properties", is_static=True):
        batch = chunk.to_record_batch()
        if "RecordingInfo:name" in batch.schema.names:
            name = batch.column("RecordingInfo:name").to_pylist()[-1][0]
    return {
        "recordings": [{"application_id": r.application_id, "recording_id": r.recording_id} for r in recs],
        "recording_name": name,
        "blueprints": [{"application_id": b.application_id, "recording_id": b.recording_id} for b in bps],
    }


def read_blueprint_views(path) -> list[dict]:
    """The views of the blueprint stored in an .rrd: class, name, origin, contents.

    Examples
    --------
    >>> # [v["name"] for v in read_blueprint_views("run.rrd")]
    """
    reader = _open_reader(path)
    blueprints = reader.blueprints()
    if not blueprints:
        return []
    views: dict[str, dict] = {}
    for chunk in reader.stream(store=blueprints[0]):
        entity = chunk.entity_path.lstrip("/")
        if not entity.startswith("view/"):
            continue
        batch = chunk.to_record_batch()
        key = entity.split("/")[1]
        v = views.setdefault(key, {"class": None, "name": None, "origin": None, "contents": []})
        for col, slot in (
            ("ViewBlueprint:class_identifier", "class"),
            ("ViewBlueprint:display_name", "name"),
            ("ViewBlueprint:space_origin", "origin"),
        ):
            if col in batch.schema.names:
                v[slot] = batch.column(col).to_pylist()[-1][0]
        if "ViewContents:query" in batch.schema.names:
            v["contents"] = batch.column("ViewContents:query").to_pylist()[-1]
    return list(views.values())
