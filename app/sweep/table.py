"""The results table: one Parquet file per finished run, read back as one dataset.

``DIR/rows/<run_key>.parquet`` holds one row, written to a hidden temporary file and
renamed into place, so a sweep killed at any moment leaves only whole rows (a hidden
``.tmp`` file is ignored by the reader and removed by ``--resume``). A run's key says
what it computed, so ``--resume`` skips the keys already present and does every run
exactly once.

Every row has the spec (name, hash and the spec itself as JSON), the arm and its
overrides, the configuration hash, the git commit, the seed, and every figure of the
run's ``result.json`` as the bench reads them (``app.bench.row_from_result``).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from app.bench import BOOL_FIELDS, METRIC_FIELDS
from app.errors import UsageError

_STR = (
    "run_key",
    "id",
    "arm",
    "arm_kind",
    "overrides",
    "label",
    "scene_label",
    "kind",
    "mode",
    "scene",
    "config_hash",
    "spec_name",
    "spec_hash",
    "spec",
    "git_commit",
    "engine",
    "status",
    "reason",
    "finished_at",
    "record",
)
_INT = ("seed", "attempts", "cable_count", "touches")
_FLOAT = tuple(f for f in METRIC_FIELDS if f not in BOOL_FIELDS) + ("robot_time_s", "wall_time_s")

SCHEMA = pa.schema(
    [pa.field(n, pa.string()) for n in _STR]
    + [pa.field(n, pa.int64()) for n in _INT]
    + [pa.field(n, pa.float64()) for n in _FLOAT]
    + [
        *(pa.field(n, pa.bool_()) for n in BOOL_FIELDS),
        pa.field("icp_rmse_per_cable_m", pa.list_(pa.float64())),
    ]
)

JOB_COLUMNS = (
    "run_key",
    "id",
    "arm",
    "arm_kind",
    "overrides",
    "label",
    "scene_label",
    "kind",
    "mode",
    "scene",
    "seed",
    "config_hash",
    "spec_name",
    "spec_hash",
    "spec",
)


def _float(v: Any) -> float | None:
    if v is None or isinstance(v, bool):
        return None if v is None else float(v)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _int(v: Any) -> int | None:
    f = _float(v)
    return None if f is None else int(round(f))


def table_row(
    job: dict[str, Any], row: dict[str, Any], engine: str, git_commit: str | None
) -> dict[str, Any]:
    """The Parquet row of one finished run: the job's identity, then the run's figures."""
    out: dict[str, Any] = {n: None for n in SCHEMA.names}
    out.update({k: v for k, v in row.items() if k in out})
    out.update({k: job.get(k) for k in JOB_COLUMNS})
    out.update(
        engine=engine,
        git_commit=git_commit,
        finished_at=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    )
    for n in _STR:
        out[n] = None if out[n] is None else str(out[n])
    for n in _INT:
        out[n] = _int(out[n])
    for n in _FLOAT:
        out[n] = _float(out[n])
    for n in BOOL_FIELDS:
        out[n] = None if out[n] is None else bool(out[n])
    per = out["icp_rmse_per_cable_m"]
    out["icp_rmse_per_cable_m"] = None if per is None else [_float(v) for v in per]
    return out


class DamagedTableError(UsageError):
    """A row file of the results table cannot be read; the message names it."""


class ResultsTable:
    """The rows of one sweep folder."""

    def __init__(self, out_dir: str | Path) -> None:
        self.folder = Path(out_dir) / "rows"

    def append(self, row: dict[str, Any]) -> Path:
        """Write one row atomically as ``rows/<run_key>.parquet``."""
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{row['run_key']}.parquet"
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".", suffix=".tmp")
        os.close(fd)
        try:
            pq.write_table(pa.Table.from_pylist([row], schema=SCHEMA), tmp)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path

    def discard_partial(self) -> list[Path]:
        """Remove the hidden temporary files of rows that a killed sweep was writing.

        A row exists only once renamed into place, so such a file is never a whole row;
        ``--resume`` calls this before it goes on (the sweep that wrote them is dead).
        Returns the paths removed.
        """
        if not self.folder.is_dir():
            return []
        partial = sorted(self.folder.glob(".*.tmp"))
        for path in partial:
            path.unlink(missing_ok=True)
        return partial

    def keys(self) -> set[str]:
        """The run keys already in the table."""
        if not self.folder.is_dir():
            return set()
        return {p.stem for p in self.folder.glob("*.parquet")}

    def read(self) -> pa.Table:
        """Every row as one Arrow table (empty, with the schema, before the first row).

        A row file that is not Parquet (truncated, emptied, overwritten) raises
        :class:`DamagedTableError` naming it.
        """
        if not self.keys():
            return SCHEMA.empty_table()
        try:
            return ds.dataset(self.folder, format="parquet", schema=SCHEMA).to_table()
        except (pa.ArrowException, OSError) as err:
            for path in sorted(self.folder.glob("*.parquet")):
                try:
                    pq.read_table(path, schema=SCHEMA)
                except (pa.ArrowException, OSError) as bad:
                    why = str(bad).splitlines()[0] if str(bad) else type(bad).__name__
                    raise DamagedTableError(
                        f"{path}: damaged results row ({why}): delete it and the sweep's "
                        "--resume runs that job again"
                    ) from None
            raise DamagedTableError(
                f"{self.folder}: the results table cannot be read: {err}"
            ) from None

    def rows(self) -> list[dict[str, Any]]:
        return self.read().to_pylist()


def rows_in_order(rows: Iterable[dict[str, Any]], order: list[str]) -> list[dict[str, Any]]:
    """Rows sorted by the plan's order of run keys (unknown keys last)."""
    pos = {k: i for i, k in enumerate(order)}
    return sorted(rows, key=lambda r: pos.get(r.get("run_key"), len(pos)))
