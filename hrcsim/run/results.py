"""Writing result tables: Parquet files replaced atomically (temp file, then rename).

Two ways in:

* ``write_parquet(df, path)``: a whole table in memory, written at once;
* ``ParquetStream(path)``: a table written in pieces (one ``write`` per batch
  of episodes) so that a long run never holds it in memory. Rows go out in row
  groups of a fixed number of rows (``ROW_GROUP_ROWS``), whatever the size of
  the pieces, so the file's bytes depend only on its rows: the same run with
  another ``batch_size`` gives the same file. The rows go to a temp file
  (``.NAME.tmp-PID``) that ``commit`` renames onto ``path``; ``abort`` (or an
  exception inside a ``with`` block) deletes it. A crash leaves at most a temp
  file, which ``manifest.clear`` removes before the cell is recomputed; never a
  half-written final file.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

ROW_GROUP_ROWS = 1 << 16  # rows per Parquet row group of a streamed table
COMPRESSION = "snappy"  # pandas' default, so both ways in compress alike


def temp_path(path: Path) -> Path:
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def write_parquet(df: pd.DataFrame, path: Path) -> Path:
    """Write ``df`` to ``path`` so that a reader never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        df.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


class ParquetStream:
    """One Parquet file written piece by piece into a temp file; ``commit`` renames it into place."""

    def __init__(self, path: Path, row_group_rows: int = ROW_GROUP_ROWS):
        self.path = Path(path)
        self.tmp = temp_path(self.path)
        self.row_group_rows = int(row_group_rows)
        self.rows = 0  # rows received so far
        self._schema = None
        self._writer = None
        self._buf: list = []  # pyarrow tables not yet written
        self._buffered = 0
        self._closed = False
        self.committed = False

    def write(self, df: pd.DataFrame) -> None:
        """Append the rows of ``df`` (same columns and dtypes as the first piece)."""
        import pyarrow as pa

        self.write_table(pa.Table.from_pandas(df, preserve_index=False))

    def write_table(self, t) -> None:
        """Append the rows of the pyarrow table ``t`` (its schema, pandas metadata included, as ``write`` makes it)."""
        if self._closed:
            raise RuntimeError(f"{self.path}: stream already closed")
        if self._schema is None:
            self._schema = t.schema
            self._open()  # the temp file exists from the first piece on
        elif not t.schema.equals(self._schema, check_metadata=False):
            t = t.cast(self._schema)
        self._buf.append(t)
        self._buffered += t.num_rows
        self.rows += t.num_rows
        if self._buffered >= self.row_group_rows:
            self._flush(final=False)

    def _open(self):
        import pyarrow.parquet as pq

        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self.tmp, self._schema, compression=COMPRESSION)
        return self._writer

    def _flush(self, final: bool) -> None:
        import pyarrow as pa

        if not self._buf:
            return
        t = pa.concat_tables(self._buf)
        n = self.row_group_rows
        full = (t.num_rows // n) * n
        w = self._open()
        for k in range(0, full, n):
            w.write_table(t.slice(k, n), row_group_size=n)
        rest = t.slice(full)
        if final and rest.num_rows:
            w.write_table(rest, row_group_size=n)
            rest = rest.slice(rest.num_rows)
        self._buf = [rest] if rest.num_rows else []
        self._buffered = rest.num_rows

    def commit(self) -> Path:
        """Write what is buffered, close the file and rename it onto ``path``."""
        if self._schema is None:
            raise RuntimeError(f"{self.path}: nothing was written (not even an empty piece)")
        self._flush(final=True)
        self._open().close()
        self._writer = None
        self._closed = True
        os.replace(self.tmp, self.path)
        self.committed = True
        return self.path

    def abort(self) -> None:
        """Drop the temp file; the final file (if an older one exists) is left as it was."""
        if self.committed:
            return
        self._closed = True
        self._buf = []
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # the file is deleted anyway
                pass
            self._writer = None
        self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> "ParquetStream":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None or not self._closed:
            self.abort()


def concat_parquet(parts: list[Path], path: Path, offset_column: str | None = None,
                   offsets: list[int] | None = None) -> Path:
    """The streamed tables ``parts`` one after the other, as one file at ``path`` (written like a stream).

    ``offset_column``: a column of row numbers (``row`` of the trajectories and actions tables),
    shifted by ``offsets[j]`` in part ``j``. Row groups are re-cut at ``ROW_GROUP_ROWS`` rows, so the
    file is byte for byte the one a single stream of the same rows writes (``hrcsim merge``).
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    with ParquetStream(path) as out:
        for j, part in enumerate(parts):
            pf = pq.ParquetFile(part)
            if pf.num_row_groups == 0:  # no rows, but the schema (a shard without actions, say)
                out.write_table(pf.schema_arrow.empty_table())
            for g in range(pf.num_row_groups):
                t = pf.read_row_group(g)
                if offset_column is not None and offsets[j]:
                    k = t.schema.get_field_index(offset_column)
                    col = pc.add(t.column(k), pa.scalar(offsets[j], t.schema.field(k).type))
                    t = t.set_column(k, t.schema.field(k), col)
                out.write_table(t)
        return out.commit()
