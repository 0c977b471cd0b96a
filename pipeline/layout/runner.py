"""Running a layout study: its chunks on Dask (or in this process), each finished chunk written
at once, atomically, as its own Parquet file; resume; the assembled table.

The results folder ``DIR``::

    DIR/study.json               what the folder belongs to (task, model, settings: study.identity)
    DIR/chunks/chunk-NNNNNN.parquet   one per finished chunk, the identity and a checksum in its metadata
    DIR/layout.parquet           every placement, once all chunks are done (pipeline.layout.outputs)

Chunks are written by this process (the Dask client) as their results arrive, so the workers
need no access to ``DIR``; a run killed at any moment loses at most the chunks in flight (a file
appears under its final name only when complete). ``resume`` keeps the chunks already written
for the same identity and computes the others; a folder written for another identity is refused
in one line, with or without ``resume``. Each chunk carries the SHA-256 of its identity, its
index and every value it holds (:func:`chunk_checksum`): on resume a chunk that cannot be read
(flipped bytes), whose values do not match its checksum (altered), or that has none, is computed
again, with a note naming it and why. Every chunk's content depends only on the study (its
chain of warm starts is fixed by the grid), so a resumed run gives the same table as an
uninterrupted one, and a cluster the same as this process.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import InputError, one_line
from pipeline.layout.evaluate import Bound, bind, columns, evaluate_chunk
from pipeline.layout.study import Chunk, Study, differences, identity, identity_key
from pipeline.util.files import atomic_path, write_json

CHUNK_DIR = "chunks"
CHECKSUM_KEY = "sha256"  # in a chunk's layout metadata: chunk_checksum of what it holds
STUDY_FILE = "study.json"
META_KEY = b"pipeline.layout"  # Parquet schema metadata: the identity (JSON)
PROGRESS_LINES_EVERY = 10.0  # s: without a terminal, a progress line at most this often (and at 10 % steps)
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# Dask's statistical profiler samples the worker's stack every 10 ms; on these CPU-bound Python
# chunks it cost 20-30 % of a worker's speed (measured against the same chunks run in the
# worker's main thread), so the LocalCluster's workers run without it. For `dask worker`
# processes: DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}

_ARROW = {
    "int": pa.int64(),
    "float": pa.float64(),
    "bool": pa.bool_(),
    "str": pa.string(),
    "floats": pa.list_(pa.float64()),
}


def schema(bound: Bound, metadata: dict[str, Any] | None = None) -> pa.Schema:
    """The table's Arrow schema, with the identity (and anything else given) as metadata."""
    fields = [pa.field(name, _ARROW[kind]) for name, kind in columns(bound)]
    meta = {META_KEY: json.dumps(metadata, sort_keys=True).encode()} if metadata is not None else None
    return pa.schema(fields, metadata=meta)


def _type_name(t: pa.DataType) -> str:
    """A column type by what it holds: Parquet renames a list's item field ("item" -> "element")."""
    return f"list<{_type_name(t.value_type)}>" if pa.types.is_list(t) else str(t)


def chunk_checksum(ident: dict[str, Any], index: int, table: pa.Table) -> str:
    """The SHA-256 of a chunk: its study's identity, its index, its columns' names and types,
    and every value (canonical JSON: floats in their shortest exact form, so the values read
    back from the Parquet file give the same digest as the ones written)."""
    body = {
        "identity": ident,
        "chunk": index,
        "schema": [[f.name, _type_name(f.type)] for f in table.schema],
        "values": table.to_pydict(),
    }
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def chunk_table(bound: Bound, cols: dict[str, list], meta_base: dict[str, Any], index: int) -> pa.Table:
    """A finished chunk's table, its identity, index and checksum in its metadata."""
    table = pa.Table.from_pydict(cols, schema=schema(bound))
    meta = {**meta_base, "chunk": index, CHECKSUM_KEY: chunk_checksum(meta_base["identity"], index, table)}
    return table.replace_schema_metadata({META_KEY: json.dumps(meta, sort_keys=True).encode()})


def write_parquet(path: Path, table: pa.Table) -> Path:
    """A Parquet file written atomically (never half a file under ``path``)."""
    with atomic_path(path) as tmp:
        # each page's CRC too: flipped bytes in the data are found by the reader, before decoding
        pq.write_table(table, tmp, write_page_checksum=True)
    return path


def table_metadata(path: Path) -> dict[str, Any] | None:
    """The layout metadata of a Parquet file (None if it has none or cannot be read)."""
    try:
        meta = pq.read_schema(path).metadata or {}
        return json.loads(meta[META_KEY])
    except (OSError, KeyError, ValueError, pa.ArrowException):
        return None


def chunk_path(out_dir: Path, index: int) -> Path:
    return out_dir / CHUNK_DIR / f"chunk-{index:06d}.parquet"


# ---------------------------------------------------------------------------------------------
# The results folder
# ---------------------------------------------------------------------------------------------


def _refuse_other(out_dir: Path, found: dict[str, Any], ident: dict[str, Any]) -> None:
    diff = differences(found, ident)
    if diff:
        shown = ", ".join(diff[:4]) + (", ..." if len(diff) > 4 else "")
        raise InputError(
            f"--out {out_dir}: holds a layout study of another task, model or settings ({shown} differ); "
            "use another folder, or remove this one"
        )


def _read_chunk(path: Path) -> tuple[pa.Table | None, dict[str, Any] | None, str | None]:
    """A chunk file's table and layout metadata, or why it cannot be read (flipped bytes raise
    anything from Thrift's OSError to Arrow's errors; none of them is a traceback here)."""
    try:
        table = pq.read_table(path, page_checksum_verification=True)
    except (OSError, ValueError, EOFError, pa.ArrowException) as exc:
        why = one_line(exc)
        return None, None, f"it cannot be read ({why if len(why) <= 120 else why[:117] + '...'})"
    try:
        meta = json.loads((table.schema.metadata or {})[META_KEY])
    except (KeyError, ValueError, UnicodeDecodeError):
        return table, None, "it has no layout metadata"
    if not isinstance(meta, dict):
        return table, None, "its layout metadata is not an object"
    return table, meta, None


def _verified(table: pa.Table, meta: dict[str, Any]) -> str | None:
    """None if a chunk's values match its checksum, else what is wrong."""
    ident, index, expected = meta.get("identity"), meta.get("chunk"), meta.get(CHECKSUM_KEY)
    if not isinstance(expected, str):
        return "it carries no checksum (an older version wrote it)"
    if not isinstance(ident, dict) or not isinstance(index, int):
        return "its metadata lacks the identity or the index"
    if chunk_checksum(ident, index, table.replace_schema_metadata(None)) != expected:
        return "its values do not match its checksum (altered or damaged)"
    return None


def prepare_folder(
    out_dir: Path,
    ident: dict[str, Any],
    chunk_list: Sequence[Chunk],
    resume: bool,
    replace_other: bool = False,
    note: Callable[[str], None] | None = None,
) -> dict[int, pa.Table]:
    """Check ``out_dir`` against the study and record it there; the chunks already done, read
    and verified against their checksums (only with ``resume``; without it every chunk is
    computed again and overwritten). A folder of another study is refused, or with
    ``replace_other`` its chunks are removed. ``note`` gets one line per chunk that is computed
    again because it is damaged (cannot be read, altered values, no checksum, misplaced)."""
    study_file = out_dir / STUDY_FILE
    if study_file.exists():
        try:
            found = json.loads(study_file.read_text(encoding="utf-8")).get("identity")
        except (OSError, ValueError, AttributeError):
            found = None
        if not isinstance(found, dict):
            raise InputError(f"--out {out_dir}: {STUDY_FILE} is not a layout study's; use another folder")
        if not replace_other:
            _refuse_other(out_dir, found, ident)
    done: dict[int, pa.Table] = {}
    sizes = {c.index: c.size for c in chunk_list}
    places = {chunk_path(out_dir, c.index) for c in chunk_list}
    for path in sorted((out_dir / CHUNK_DIR).glob("chunk-*.parquet")):
        if not resume:  # only the identity matters: a chunk of another study is refused
            meta = table_metadata(path)
            found = meta.get("identity") if isinstance(meta, dict) else None
            if not isinstance(found, dict):
                continue  # not ours, or unreadable: computed again (and overwritten if it is a chunk's name)
            if replace_other and differences(found, ident):
                path.unlink()
            else:
                _refuse_other(out_dir, found, ident)
            continue
        table, meta, why = _read_chunk(path)
        if why is None:
            why = _verified(table, meta)
            if why is None and differences(meta["identity"], ident):  # whole, and another study's
                if replace_other:
                    path.unlink()
                    continue
                _refuse_other(out_dir, meta["identity"], ident)
        if why is None:
            index = meta["chunk"]
            if index not in sizes or path != chunk_path(out_dir, index):
                why = f"it holds chunk {index}, which is not this file's place in the grid"
            elif table.num_rows != sizes[index]:
                why = f"it holds {table.num_rows} rows, the chunk {sizes[index]}"
        if why is not None:
            if note is not None:
                fate = "computed again" if path in places else "not used (no chunk of this grid has its name)"
                note(f"layout: {path.name} is {fate}: {why}")
            continue
        done[index] = table.replace_schema_metadata(None)
    for stale in (out_dir / CHUNK_DIR).glob(".chunk-*.part"):  # what a killed run was writing
        stale.unlink(missing_ok=True)
    write_json(study_file, {"identity": ident})
    return done


# ---------------------------------------------------------------------------------------------
# Where chunks run
# ---------------------------------------------------------------------------------------------


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: on the cluster at ``scheduler`` (used as it is), or on a new
    ``LocalCluster`` of ``workers`` single-threaded worker processes (default: one per core);
    ``workers = 0`` yields None: chunks run in this process, without Dask."""
    if scheduler is None and workers == 0:
        yield None
        return
    import dask
    from distributed import Client, LocalCluster

    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.ERROR)
    cluster = None
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--scheduler: cannot connect to {scheduler}: {exc}") from None
        else:
            n = workers or os.cpu_count() or 1
            with dask.config.set(WORKER_CONFIG):  # the nannies hand it to their workers
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    # the scheduler's HTTP server runs even without a dashboard (None still binds
                    # 8787): any free port, so a second cluster (bench's 1 then 2 workers, or a
                    # user's own Dask) does not print "Port 8787 is already in use"
                    dashboard_address=":0",
                    silence_logs=logging.ERROR,
                    env=WORKER_ENV,
                )
            client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
        quiet.setLevel(level)


def describe_client(client: Any) -> str:
    if client is None:
        return "this process (no Dask)"
    workers = client.scheduler_info().get("workers", {})
    threads = sum(w.get("nthreads", 1) for w in workers.values())
    return f"Dask at {client.scheduler.address}: {len(workers)} workers, {threads} threads"


# ---------------------------------------------------------------------------------------------
# Progress
# ---------------------------------------------------------------------------------------------


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = round(seconds)
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h} h {m:02d} min" if h else (f"{m} min {s:02d} s" if m else f"{s} s")


class Progress:
    """Placements done, rate and time left: a tqdm bar when stderr is a terminal, otherwise a
    line now and then (at least every 10 % and at most every :data:`PROGRESS_LINES_EVERY` s)."""

    def __init__(self, total: int, already: int, say: Callable[[str], None] | None, bar: bool | None = None):
        self.total, self.done, self.start_done = total, already, already
        self.say = say
        self.t0 = time.perf_counter()
        self._last_line, self._last_share = self.t0, already / max(total, 1)
        self.bar = None
        if say is not None and (sys.stderr.isatty() if bar is None else bar):
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=already, unit="placement", desc="layout", file=sys.stderr)

    def rate(self) -> float:
        dt = time.perf_counter() - self.t0
        return (self.done - self.start_done) / dt if dt > 0 else math.nan

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
            return
        if self.say is None:
            return
        now, share = time.perf_counter(), self.done / max(self.total, 1)
        if self.done < self.total and now - self._last_line < PROGRESS_LINES_EVERY and share - self._last_share < 0.1:
            return
        self._last_line, self._last_share = now, share
        rate = self.rate()
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        self.say(
            f"layout: {self.done}/{self.total} placements, {rate:.3g} per second"
            + (f", about {_duration(left)} left" if self.done < self.total else "")
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------------------------


@dataclass
class StudyRun:
    """A finished run: the whole table (placement order), the identity, and what ran."""

    table: pa.Table
    identity: dict[str, Any]
    bound: Bound
    chunks: int
    chunks_resumed: int
    placements_run: int
    seconds: float  # wall time of the chunks computed in this run

    @property
    def rate(self) -> float:
        return self.placements_run / self.seconds if self.seconds > 0 else math.nan


def run_chunks(
    study: Study,
    pending: Sequence[Chunk],
    client: Any,
    done: Callable[[Chunk, dict[str, list]], None],
) -> None:
    """Compute ``pending`` chunks (on ``client``, or here when it is None), calling ``done`` with
    each chunk's columns as soon as it is finished."""
    if client is None:
        for chunk in pending:
            done(chunk, evaluate_chunk(study, chunk))
        return
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    by_key = {}
    futures = []
    for chunk in pending:
        f = client.submit(evaluate_chunk, study, chunk, key=f"layout-{token}-chunk-{chunk.index:06d}", pure=False)
        by_key[f.key] = chunk
        futures.append(f)
    try:
        for f in as_completed(futures):
            try:
                cols = f.result()
            except ImportError as exc:  # a worker without the project (or another version of it)
                raise InputError(
                    f"a Dask worker cannot run the study: {exc} (the project must be installed on every worker)"
                ) from None
            done(by_key[f.key], cols)
            f.release()
    except BaseException:
        for f in futures:
            f.cancel()
        raise


def run_study(
    study: Study,
    exp=None,
    out_dir: str | Path | None = None,
    client: Any = None,
    resume: bool = False,
    say: Callable[[str], None] | None = None,
    bar: bool | None = None,
    replace_other: bool = False,
) -> StudyRun:
    """Run ``study`` (its experiment ``exp`` if already prepared): chunks on ``client`` (None:
    in this process), written to ``out_dir/chunks`` as they finish (None: kept in memory).
    ``replace_other``: a folder written for another study is emptied instead of refused."""
    bound = bind(study, exp)
    ident = identity(study, bound.exp)
    meta_base = {"identity": ident, "key": identity_key(ident)}
    chunk_list = study.chunks()
    out = Path(out_dir) if out_dir is not None else None
    memory: dict[int, pa.Table] = {}  # every chunk's table (without its metadata), resumed or computed
    if out is not None:
        # read back, a list column's item is Parquet's "element": cast to the table's own types
        plain = schema(bound)
        resumed = prepare_folder(out, ident, chunk_list, resume, replace_other, say)
        memory.update({index: table.cast(plain) for index, table in resumed.items()})
    already = set(memory)
    pending = [c for c in chunk_list if c.index not in already]
    if say:
        size = max((c.size for c in chunk_list), default=0)
        say(
            f"layout: {study.size} placements in {len(chunk_list)} chunks of up to {size}"
            + (f"; {len(already)} chunks done already" if already else "")
            + f"; on {describe_client(client)}"
        )
    progress = Progress(study.size, sum(c.size for c in chunk_list if c.index in already), say, bar)
    t0 = time.perf_counter()

    def finished(chunk: Chunk, cols: dict[str, list]) -> None:
        table = chunk_table(bound, cols, meta_base, chunk.index)
        if out is not None:
            write_parquet(chunk_path(out, chunk.index), table)
        memory[chunk.index] = table.replace_schema_metadata(None)
        progress.update(chunk.size)

    try:
        run_chunks(study, pending, client, finished)
    finally:
        progress.close()
    seconds = time.perf_counter() - t0
    # the tables in memory: the resumed ones as verified, not read again from a disk that may
    # have changed them since
    parts = [memory[c.index] for c in chunk_list]
    table = pa.concat_tables(parts) if parts else None
    table = table.sort_by("index").replace_schema_metadata({META_KEY: json.dumps(meta_base, sort_keys=True).encode()})
    if table.num_rows != study.size or table.column("index").to_pylist() != list(range(study.size)):
        raise RuntimeError(f"layout: the chunks hold {table.num_rows} rows, the grid {study.size} placements")
    return StudyRun(
        table=table,
        identity=ident,
        bound=bound,
        chunks=len(chunk_list),
        chunks_resumed=len(already),
        placements_run=sum(c.size for c in pending),
        seconds=seconds,
    )
