"""Array files (NPZ, or Parquet with pyarrow) and the partial output of an unfinished run.

A run with an output ``OUT`` keeps the chunks it has finished in the folder ``OUT.partial``:
a ``manifest.json`` (what run it is: a fingerprint of the problem, the targets, the chunk
size; and which segment file holds which chunks) and ``segment-NNNNNN.npz`` files, each
holding the chunks finished since the previous one. The first segment is written as soon
as a chunk is finished, then at most every ``FLUSH_SECONDS`` while the run goes, and once
more when it stops (finished, Ctrl-C, an error); every file is written whole or not at all
(``wbik.files``), a segment before the manifest that names it, so a run killed at any
moment leaves a partial output that ``resume`` reads, losing at most the last
``FLUSH_SECONDS`` of work. Once ``OUT`` is written the folder is removed.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np

from ..errors import WbikError
from ..files import atomic_path, write_text
from .batch import ChunkResult

FORMAT = "wbik-batch-partial/1"
FLUSH_SECONDS = 1.0
SUFFIXES = (".npz", ".parquet")


def partial_folder(out: str | Path) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".partial")


def check_output(out: str | Path, what: str = "--out") -> Path:
    """The output's suffix (and pyarrow for Parquet), before any work."""
    from ..files import check_writable

    out = Path(out)
    if out.suffix not in SUFFIXES:
        raise WbikError(f"{what} {out}: the file name must end in .npz or .parquet")
    if out.suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise WbikError(f"{what} {out}: writing Parquet needs pyarrow (pip install "
                            "pyarrow); or write .npz") from None
    check_writable(out, what)
    folder = partial_folder(out)
    if folder.exists() and not folder.is_dir():
        raise WbikError(f"{what} {out}: {folder} (where an unfinished run keeps its chunks) "
                        "is a file; remove it")
    return out


def write_arrays(path: str | Path, rows: dict, meta: dict, extra: dict | None = None) -> None:
    """``rows``: arrays of one row per target; ``extra``: other arrays (a map's grid, its
    orientations, the reachability per position). NPZ: every array under its name, ``meta``
    as a JSON string under ``meta``; Parquet: one column per scalar of a row (matrices split
    into columns, named by ``meta``'s ``target_columns``, ``q_columns``,
    ``residual_columns``), ``meta`` and ``extra`` in the schema's metadata under ``wbik``.
    Whole or not at all."""
    path, extra = Path(path), extra or {}
    if path.suffix == ".parquet":
        _write_parquet(path, rows, meta, extra)
        return
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **rows, **extra)


def _write_parquet(path: Path, rows: dict, meta: dict, extra: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = {"targets": meta["target_columns"], "residuals": meta["residual_columns"],
             "q": [f"q.{c}" for c in meta["q_columns"]]}
    columns = {}
    for key, a in rows.items():
        a = np.asarray(a)
        if a.ndim == 1:
            columns[key] = a
        else:
            for j, name in enumerate(names.get(key, [f"{key}.{j}" for j in range(a.shape[1])])):
                columns[name] = a[:, j]
    info = {**meta, "arrays": {k: np.asarray(v).tolist() for k, v in extra.items()}}
    table = pa.table(columns).replace_schema_metadata({"wbik": json.dumps(info)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_arrays(path: str | Path) -> tuple[dict, dict]:
    """(arrays, meta) of an NPZ written by ``write_arrays``."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
        meta = json.loads(str(data["meta"])) if "meta" in data.files else {}
    return arrays, meta


class Partial:
    """The partial output of one run (see the module)."""

    def __init__(self, folder: str | Path, fingerprint: str, chunks: int, chunk_size: int,
                 targets: int):
        self.folder = Path(folder)
        self.manifest = {"format": FORMAT, "fingerprint": fingerprint, "chunks": chunks,
                         "chunk_size": chunk_size, "targets": targets, "segments": []}
        self.buffer: dict[int, ChunkResult] = {}
        self.last_flush = time.monotonic()
        self.kept = 0  # chunks on disk

    def open(self, resume: bool) -> dict[int, ChunkResult]:
        """The chunks a previous run of the same problem kept (with ``resume``); without it,
        a partial output in the way is an error (its work would be lost)."""
        path = self.folder / "manifest.json"
        if not self.folder.exists():
            return {}
        if not resume:
            raise WbikError(f"{self.folder} holds the chunks of an unfinished run: add "
                            "--resume to complete it (the finished chunks are not solved "
                            "again), or remove the folder to start afresh")
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError):
            raise WbikError(f"{self.folder}: no readable manifest.json; not a partial output "
                            "of wbik (remove the folder to start afresh)") from None
        mine = self.manifest
        if old.get("format") != FORMAT or old.get("fingerprint") != mine["fingerprint"]:
            differs = [k for k in ("targets", "chunk_size") if old.get(k) != mine[k]]
            detail = (", ".join(f"{k} {old.get(k)} there, {mine[k]} now" for k in differs)
                      or "another robot, frame, targets, seed or options")
            raise WbikError(f"{self.folder} is the partial output of a different run "
                            f"({detail}): --resume completes the same run only; remove the "
                            "folder to start afresh")
        done = {}
        for seg in old["segments"]:
            try:
                with np.load(self.folder / seg["file"], allow_pickle=False) as data:
                    starts = data["offsets"]
                    for j, k in enumerate(data["chunks"].tolist()):
                        a, b = int(starts[j]), int(starts[j + 1])
                        done[k] = ChunkResult(*(data[f][a:b] for f in ChunkResult.FIELDS))
            except (OSError, ValueError, KeyError) as exc:
                raise WbikError(f"{self.folder}: cannot read {seg['file']} ({exc}); remove the "
                                "folder to start afresh") from None
        mine["segments"] = old["segments"]
        self.kept = len(done)
        return done

    def add(self, k: int, result: ChunkResult) -> None:
        self.buffer[k] = result
        if not self.manifest["segments"] or time.monotonic() - self.last_flush >= FLUSH_SECONDS:
            self.flush()

    def flush(self) -> None:
        """The buffered chunks as one more segment, then the manifest naming it."""
        self.last_flush = time.monotonic()
        if not self.buffer:
            return
        self.folder.mkdir(exist_ok=True)
        ks = sorted(self.buffer)
        parts = [self.buffer[k] for k in ks]
        sizes = [len(p.converged) for p in parts]
        name = f"segment-{len(self.manifest['segments']) + 1:06d}.npz"
        arrays = {f: np.concatenate([getattr(p, f) for p in parts]) for f in ChunkResult.FIELDS}
        with atomic_path(self.folder / name) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, chunks=np.array(ks, dtype=np.int64),
                     offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64), **arrays)
        self.manifest["segments"].append({"file": name, "chunks": len(ks)})
        write_text(self.folder / "manifest.json", json.dumps(self.manifest, indent=1) + "\n")
        self.kept += len(ks)
        self.buffer.clear()

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
