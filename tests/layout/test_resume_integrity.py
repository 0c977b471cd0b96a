"""``layout --resume`` over damaged chunks (issue 23): every chunk carries the SHA-256 of its
identity, index and values (and each Parquet page its CRC); a chunk whose bytes were flipped (in
its footer, or in a data page), whose values were altered under the right identity (and the old
checksum), or that has no checksum is computed again with one note naming it, and the run ends
with the table of a clean run. A tiny grid of the 2R arm: 6 placements in 4 chunks, seconds."""

from __future__ import annotations

import json
import math

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import TASKS

from pipeline.cli import main
from pipeline.layout import runner
from pipeline.layout.evaluate import TIMING_COLUMNS

TASK = TASKS / "task_a.toml"
GRID = ["--x", "-0.1", "0.1", "3", "--z", "-0.05", "0.05", "2", "--chunk", "2", "--no-standard", "--workers", "0"]


def same_table(a: pa.Table, b: pa.Table) -> bool:
    """Equal tables, NaN equal to NaN, the timing columns left out."""
    a, b = a.drop(list(TIMING_COLUMNS)), b.drop(list(TIMING_COLUMNS))
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        for u, v in zip(a[name].to_pylist(), b[name].to_pylist(), strict=True):
            if u != v and not (isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v)):
                return False
    return True


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A clean run's folder, its table and its chunk files' bytes."""
    out = tmp_path_factory.mktemp("clean")
    assert main(["layout", str(TASK), *GRID, "--out", str(out)]) == 0
    chunks = {p.name: p.read_bytes() for p in sorted((out / runner.CHUNK_DIR).glob("chunk-*.parquet"))}
    assert len(chunks) == 4  # 2 rows of 3, each split in 2 (at most 2 per chunk)
    return out, pq.read_table(out / "layout.parquet"), chunks


def test_every_chunk_carries_a_checksum_of_its_identity_and_values(clean):
    out, _, chunks = clean
    for name in chunks:
        table = pq.read_table(out / runner.CHUNK_DIR / name)
        meta = json.loads(table.schema.metadata[runner.META_KEY])
        assert meta["chunk"] == int(name[6:12])
        assert meta[runner.CHECKSUM_KEY] == runner.chunk_checksum(
            meta["identity"], meta["chunk"], table.replace_schema_metadata(None)
        )
        # another index or another identity gives another digest: a chunk cannot pass for another
        plain = table.replace_schema_metadata(None)
        assert runner.chunk_checksum(meta["identity"], meta["chunk"] + 1, plain) != meta[runner.CHECKSUM_KEY]
        assert runner.chunk_checksum({**meta["identity"], "x": 1}, meta["chunk"], plain) != meta[runner.CHECKSUM_KEY]


def _flip(data: bytes, at: int, count: int = 16) -> bytes:
    b = bytearray(data)
    for i in range(at, at + count):
        b[i] ^= 0xFF
    return bytes(b)


def _altered(path) -> bytes:
    """The chunk with one objective value changed, written again with its metadata as it was
    (the right identity, index and the old checksum), as a hand edit would leave it."""
    table = pq.read_table(path)
    values = table.column("objective_value").to_pylist()
    k = next(i for i, v in enumerate(values) if v is not None and math.isfinite(v))
    values[k] *= 0.5  # a better objective than the study found: resume must not believe it
    i = table.column_names.index("objective_value")
    altered = table.set_column(i, table.field(i), pa.array(values, pa.float64()))
    sink = pa.BufferOutputStream()
    pq.write_table(altered.replace_schema_metadata(table.schema.metadata), sink)
    return sink.getvalue().to_pybytes()


def _unsigned(path) -> bytes:
    """The chunk as an older version wrote it: the identity, no checksum."""
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[runner.META_KEY])
    del meta[runner.CHECKSUM_KEY]
    sink = pa.BufferOutputStream()
    pq.write_table(table.replace_schema_metadata({runner.META_KEY: json.dumps(meta).encode()}), sink)
    return sink.getvalue().to_pybytes()


def test_resume_recomputes_a_corrupted_and_an_altered_chunk_to_the_clean_table(clean, tmp_path, capsys):
    src, reference, chunks = clean
    out = tmp_path / "out"
    (out / runner.CHUNK_DIR).mkdir(parents=True)
    (out / runner.STUDY_FILE).write_bytes((src / runner.STUDY_FILE).read_bytes())
    names = sorted(chunks)
    for name in names:
        (out / runner.CHUNK_DIR / name).write_bytes(chunks[name])
    footer = len(chunks[names[0]]) - 8 - 200  # the footer's schema: "Invalid base64 input"
    damaged = {
        names[0]: _flip(chunks[names[0]], footer),
        names[1]: _altered(src / runner.CHUNK_DIR / names[1]),
        names[2]: _flip(chunks[names[2]], len(chunks[names[2]]) // 4),  # a data page: its CRC fails
    }
    for name, data in damaged.items():
        (out / runner.CHUNK_DIR / name).write_bytes(data)
    capsys.readouterr()
    assert main(["layout", str(TASK), *GRID, "--out", str(out), "--resume", "--json"]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    notes = [line for line in captured.err.splitlines() if "is computed again" in line]
    assert len(notes) == 3, captured.err
    for name, note in zip(sorted(damaged), notes, strict=True):
        assert note.startswith(f"layout: {name} is computed again: "), note
    assert "it cannot be read (" in notes[0] and "it cannot be read (" in notes[2]
    assert notes[1].endswith("its values do not match its checksum (altered or damaged)")
    summary = json.loads(captured.out)
    rows = [pq.read_metadata(src / runner.CHUNK_DIR / n).num_rows for n in damaged]
    assert summary["chunks_resumed"] == 1 and summary["placements_run"] == sum(rows)
    assert same_table(pq.read_table(out / "layout.parquet"), reference)
    # the chunks written again carry their checksums: a second resume computes nothing
    assert main(["layout", str(TASK), *GRID, "--out", str(out), "--resume", "--json"]) == 0
    captured = capsys.readouterr()
    assert "is computed again" not in captured.err
    assert json.loads(captured.out)["chunks_resumed"] == 4
    assert same_table(pq.read_table(out / "layout.parquet"), reference)


def test_resume_recomputes_a_chunk_without_a_checksum_with_a_note(clean, tmp_path, capsys):
    src, reference, chunks = clean
    out = tmp_path / "out"
    (out / runner.CHUNK_DIR).mkdir(parents=True)
    (out / runner.STUDY_FILE).write_bytes((src / runner.STUDY_FILE).read_bytes())
    names = sorted(chunks)
    for name in names:
        (out / runner.CHUNK_DIR / name).write_bytes(chunks[name])
    (out / runner.CHUNK_DIR / names[3]).write_bytes(_unsigned(src / runner.CHUNK_DIR / names[3]))
    capsys.readouterr()
    assert main(["layout", str(TASK), *GRID, "--out", str(out), "--resume", "--json"]) == 0
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if "is computed again" in line]
    assert notes == [f"layout: {names[3]} is computed again: it carries no checksum (an older version wrote it)"]
    assert json.loads(captured.out)["chunks_resumed"] == 3
    assert same_table(pq.read_table(out / "layout.parquet"), reference)
