"""The pose job's OUT folder as a store of committed images: lock, manifest, batched Parquet files.

    OUT/
      .lock                    held (``fcntl.flock``) by the one job writing OUT
      manifest.jsonl           append-only, each line fsynced: a header (method, seed, config
                               digest, dataset, split), then one line per committed batch or rewrite
      estimates/part-<run>-<n>.parquet   a Parquet dataset, many images per file
      traces/part-<run>-<n>.parquet      the same images' per-iteration rows
      recordings/<scene_id:06d>_<im_id:06d>.rrd

Commit protocol: an image's estimate rows, trace rows and recording are written first (each file
atomically), then one manifest line names the batch's files and images. An image is committed
when, and only when, the manifest says so; files the manifest does not name are leftovers of a
killed job and are removed when the next job opens OUT, as are stale ``*.tmp`` files and the
recordings of images not committed. A resume reads the manifest alone. :func:`committed_parts`
gives the readers the files to read.

A commit stopped at any point (``KeyboardInterrupt`` between two steps, or the process killed)
leaves either its whole batch committed or none of it, and the store's buffer never holds a
batch whose manifest line is written: committing again after an interrupted commit cannot
commit an image twice.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from plausible.datasets import atomic
from plausible.schemas import estimates as S
from plausible.schemas.traces import TRACES_SCHEMA

MANIFEST = "manifest.jsonl"
LOCK = ".lock"
FORMAT_VERSION = 1
HEADER_FIELDS = ("method", "seed", "config_digest", "dataset", "split")  # what must match to share an OUT
RECORDING_NAME = re.compile(r"(\d+)_(\d+)\.rrd")  # recordings/<scene_id:06d>_<im_id:06d>.rrd


class OutputError(RuntimeError):
    """OUT cannot be used: not writable, locked by another job, or holding another run."""


def crash_point(step: str) -> None:
    """Called after each step of a commit (``recording``, ``estimates``, ``traces``, ``manifest``);
    does nothing. The commit-protocol tests replace it to kill the job there."""


# --------------------------------------------------------------------------- manifest
@dataclass
class Manifest:
    """The replayed manifest: the run's header and which files hold which committed images."""

    header: dict | None = None
    parts: dict[str, list] = field(default_factory=dict)  # estimates file -> [[scene, im, status], ...]
    traces: set[str] = field(default_factory=set)  # traces files

    def images(self) -> dict[tuple[int, int], str]:
        """``{(scene_id, im_id): status}`` of every committed image."""
        return {(s, i): st for imgs in self.parts.values() for s, i, st in imgs}

    def apply(self, entry: dict) -> None:
        """Replay one manifest line."""
        kind = entry.get("kind")
        if kind == "run":
            self.header = entry
        elif kind == "commit":
            self.parts[entry["estimates"]] = entry["images"]
            if entry.get("traces"):
                self.traces.add(entry["traces"])
        elif kind == "rewrite":
            self.parts.pop(entry["old"], None)
            if entry.get("new"):
                self.parts[entry["new"]] = entry["images"]


def read_manifest(out_dir: str | os.PathLike) -> Manifest | None:
    """Replay ``OUT/manifest.jsonl``; None when there is none. A torn last line (a job killed while
    appending it) is ignored: its batch was not committed."""
    path = Path(out_dir) / MANIFEST
    if not path.exists():
        return None
    m = Manifest()
    lines = path.read_bytes().split(b"\n")
    for n, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except ValueError as e:
            if n >= len(lines) - 2:  # the last line, unterminated
                break
            raise OutputError(f"{path}:{n + 1}: not a manifest line ({e})") from e
        m.apply(entry)
    return m


def committed_parts(out_dir: str | os.PathLike, folder: str = "estimates") -> list[Path]:
    """The committed Parquet files of ``OUT/<folder>/`` (``estimates`` or ``traces``), by name.

    Without a manifest (outputs of an older version: one file per image) every ``*.parquet``."""
    out = Path(out_dir)
    m = read_manifest(out)
    if m is None:
        return sorted((out / folder).glob("*.parquet")) if (out / folder).is_dir() else []
    names = m.parts if folder == "estimates" else m.traces
    return [out / folder / n for n in sorted(names)]


def committed_estimates_in_order(out_dir: str | os.PathLike, columns: list[str]) -> Iterator[pa.Table]:
    """The committed estimates rows of OUT (``columns`` only), in (scene_id, im_id) order, each
    image's rows in their written order, as consecutive tables: what sorting every committed
    file together gives, without holding them together.

    The files are read in the order of their first image (the manifest lists each file's
    images, and an image is in one file only); after each file, the rows below the next file's
    first image are final. What is held at once: about one file's rows, more only where images
    finished far out of order. Without a manifest (an older version's OUT) every file is read
    at once.
    """
    m = read_manifest(out_dir)
    if m is None:
        paths = committed_parts(out_dir)
        if paths:
            table = pa.concat_tables([pq.read_table(p, columns=columns, schema=S.ESTIMATES_SCHEMA) for p in paths])
            yield table.sort_by([(S.SCENE_ID, "ascending"), (S.IM_ID, "ascending")])
        return
    firsts = sorted((min((s, i) for s, i, _ in images), name) for name, images in m.parts.items() if images)
    held = None
    for j, (_, name) in enumerate(firsts):
        table = pq.read_table(Path(out_dir) / "estimates" / name, columns=columns, schema=S.ESTIMATES_SCHEMA)
        held = table if held is None else pa.concat_tables([held, table])
        if j + 1 == len(firsts):
            final = pa.array(np.ones(held.num_rows, bool))
        else:
            (scene, im), _ = firsts[j + 1]
            final = pc.or_(
                pc.less(held.column(S.SCENE_ID), scene),
                pc.and_(pc.equal(held.column(S.SCENE_ID), scene), pc.less(held.column(S.IM_ID), im)),
            )
        yield held.filter(final).sort_by([(S.SCENE_ID, "ascending"), (S.IM_ID, "ascending")])
        held = held.filter(pc.invert(final))


def config_digest(config_dict: dict) -> str:
    """A digest of a run's whole configuration (method and seed included)."""
    import hashlib

    return hashlib.sha256(json.dumps(config_dict, sort_keys=True).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- the store
class OutputStore:
    """The job's handle on OUT: opened (locked, checked, cleaned) before any work, then batches of
    images are added and committed.

    Parameters
    ----------
    out_dir : path
    header : dict
        ``method``, ``seed``, ``config_digest``, ``dataset``, ``split`` of this run; an OUT whose
        manifest holds another is refused.
    flush_images, flush_s : int, float
        Commit a batch once it holds this many images, or once its oldest is this old.
    """

    def __init__(self, out_dir: str | os.PathLike, header: dict, flush_images: int = 500, flush_s: float = 60.0):
        self.out = Path(out_dir)
        self.header = {"kind": "run", "version": FORMAT_VERSION, **{k: header[k] for k in HEADER_FIELDS}}
        self.flush_images, self.flush_s = flush_images, flush_s
        self._lock_fd = self._lock()
        try:
            self.manifest = self._open_manifest()
            self._remove_leftovers()
        except BaseException:
            self.close()
            raise
        self._token = uuid.uuid4().hex[:8]
        self._seq = 0
        self._batch: list[tuple] = []  # (key, status, rows, trace_rows)
        self._batch_t0 = 0.0

    # ------------------------------------------------------------ opening
    def _lock(self) -> int:
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as e:
            raise OutputError(f"{self.out}: cannot write the output folder ({e.strerror})") from e
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            raise OutputError(f"{self.out}: another job is writing this folder (it holds {self.out / LOCK})") from e
        probe = self.out / f".write-probe-{os.getpid()}.tmp"
        try:
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as e:
            os.close(fd)
            raise OutputError(f"{self.out}: cannot write the output folder ({e.strerror})") from e
        return fd

    def _open_manifest(self) -> Manifest:
        m = read_manifest(self.out)
        if m is None:
            if any((self.out / "estimates").glob("*.parquet")):
                raise OutputError(
                    f"{self.out}: holds estimates without a {MANIFEST} (another version's or another "
                    "tool's run); use another --out"
                )
            self._append(self.header)
            return read_manifest(self.out)
        theirs = {k: (m.header or {}).get(k) for k in HEADER_FIELDS}
        ours = {k: self.header[k] for k in HEADER_FIELDS}
        if theirs != ours:
            changed = [k for k in HEADER_FIELDS if theirs[k] != ours[k]]
            diff = ", ".join(f"{k} {theirs[k]!r} (this run: {ours[k]!r})" for k in changed)
            raise OutputError(
                f"{self.out}: holds another run ({diff}); runs are not mixed in one folder: "
                "use another --out, or delete this one"
            )
        return m

    def _remove_leftovers(self) -> None:
        """Stale temporaries, Parquet files no manifest line names and recordings of images not
        committed (a killed or interrupted job's)."""
        for folder in ("", "estimates", "traces", "recordings", "bop"):
            d = self.out / folder
            if d.is_dir():
                for tmp in d.glob("*.tmp"):
                    tmp.unlink(missing_ok=True)
        for folder, keep in (("estimates", self.manifest.parts), ("traces", self.manifest.traces)):
            d = self.out / folder
            if d.is_dir():
                for p in d.glob("*.parquet"):
                    if p.name not in keep:
                        p.unlink()
        if (self.out / "recordings").is_dir():
            committed = self.manifest.images()
            for p in (self.out / "recordings").glob("*.rrd"):
                m = RECORDING_NAME.fullmatch(p.name)
                if m and (int(m[1]), int(m[2])) not in committed:
                    p.unlink()

    def _append(self, entry: dict) -> None:
        """Append one line to the manifest and fsync it: the commit point."""
        data = (json.dumps(entry, separators=(",", ":")) + "\n").encode()
        fd = os.open(self.out / MANIFEST, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)

    # ------------------------------------------------------------ state
    def committed(self) -> dict[tuple[int, int], str]:
        """``{(scene_id, im_id): status}`` of the committed images."""
        return self.manifest.images()

    def release_failed(self, keys: Iterable[tuple[int, int]]) -> int:
        """Uncommit the failed images among ``keys``, so that they are retried: each file holding
        one is rewritten without its rows (new file, manifest line, old file removed). Returns how
        many images were released."""
        wanted = set(keys)
        released = 0
        for name, images in list(self.manifest.parts.items()):
            drop = [img for img in images if img[2] != S.STATUS_OK and (img[0], img[1]) in wanted]
            if not drop:
                continue
            keep = [img for img in images if img not in drop]
            new = None
            if keep:
                table = pq.read_table(self.out / "estimates" / name, schema=S.ESTIMATES_SCHEMA)
                gone = {(d[0], d[1]) for d in drop}
                kept = table.filter(pa.array([k not in gone for k in _keys(table)]))
                new = self._write_part("estimates", kept, self._next_name())
            entry = {"kind": "rewrite", "old": name, "new": new, "images": keep}
            self._append(entry)
            self.manifest.apply(entry)
            (self.out / "estimates" / name).unlink(missing_ok=True)
            released += len(drop)
        return released

    # ------------------------------------------------------------ adding and committing
    def add(self, key: tuple[int, int], status: str, rows: list[dict], trace_rows: list[dict]) -> None:
        """Buffer one image's rows for the next commit (its recording, if any, already written)."""
        if not self._batch:
            self._batch_t0 = time.monotonic()
        self._batch.append((tuple(key), status, rows, trace_rows))

    def due(self) -> bool:
        """Whether the buffered batch should be committed now."""
        return bool(self._batch) and (
            len(self._batch) >= self.flush_images or time.monotonic() - self._batch_t0 >= self.flush_s
        )

    def pending(self) -> int:
        """Images buffered, not yet committed."""
        return len(self._batch)

    def commit(self, before: Callable[[], None] | None = None) -> int:
        """Write the batch's estimates and traces files, then its manifest line; returns its size.

        ``before`` runs first (the job writes the batch's pending recordings there)."""
        if not self._batch:
            return 0
        if before:
            before()
        rows = [r for _, _, rs, _ in self._batch for r in rs]
        name = self._next_name()
        est = self._write_part("estimates", estimates_table(rows), name)
        crash_point("estimates")
        trows = [r for _, _, _, ts in self._batch for r in ts]
        tr = self._write_part("traces", traces_table(trows), name) if trows else None
        crash_point("traces")
        entry = {
            "kind": "commit",
            "estimates": est,
            "traces": tr,
            "images": [[k[0], k[1], st] for k, st, _, _ in self._batch],
        }
        batch, self._batch = self._batch, []  # from here on committed or lost, never buffered twice
        self._append(entry)
        self.manifest.apply(entry)
        crash_point("manifest")
        return len(batch)

    def discard(self) -> int:
        """Drop the buffered images (a stopped job's: the next job estimates them again); returns
        how many there were."""
        n, self._batch = len(self._batch), []
        return n

    def _next_name(self) -> str:
        """A new file name: this job's token and a sequence number (never one a manifest names)."""
        self._seq += 1
        return f"part-{self._token}-{self._seq - 1:06d}.parquet"

    def _write_part(self, folder: str, table: pa.Table, name: str) -> str:
        with atomic.atomic_path(self.out / folder / name, fsync=True) as tmp:
            pq.write_table(table, tmp)
        return name

    def close(self) -> None:
        """Release the lock (the buffered, uncommitted images are dropped)."""
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> OutputStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _keys(table: pa.Table) -> list[tuple[int, int]]:
    return [(s, i) for s, i in zip(table.column(S.SCENE_ID).to_pylist(), table.column(S.IM_ID).to_pylist())]


def estimates_table(rows: list[dict]) -> pa.Table:
    """Estimates rows as a table of :data:`plausible.schemas.estimates.ESTIMATES_SCHEMA`, validated."""
    table = pa.table(
        {f.name: pa.array([r.get(f.name) for r in rows], type=f.type) for f in S.ESTIMATES_SCHEMA},
        schema=S.ESTIMATES_SCHEMA,
    )
    return S.validate(table)


def traces_table(rows: list[dict]) -> pa.Table:
    """Per-iteration rows as a table of :data:`plausible.schemas.traces.TRACES_SCHEMA`."""
    return pa.table(
        {f.name: pa.array([r[f.name] for r in rows], type=f.type) for f in TRACES_SCHEMA}, schema=TRACES_SCHEMA
    )
