"""Terrain scoring jobs: an uploaded scan scored in a worker process, never in the event loop.

A job runs ``graspability.assess`` in its own (spawned, niced) process, so neither the event loop
nor the control loop competes with it for the interpreter lock; progress and the result come back
over a queue. The result is kept as arrays in memory (the map the console shows) and recorded.

Bounded (sec, #9): at most ``workers`` processes score at once, at most ``max_queued`` jobs wait
behind them and a job beyond that is refused (:class:`ScannerBusyError`, "busy") before its
upload is read; every worker is joined (killed if it will not end) so none is left a zombie;
the uploaded file is deleted once scored; a job's error names the scan, never a server path.
"""

from __future__ import annotations

import collections
import json
import logging
import multiprocessing as mp
import os
import queue
import re
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

import graspability
from app.server._recorder import SessionRecorder, point_cloud_message

__all__ = ["ScannerBusyError", "ScoredMap", "TerrainJob", "TerrainService",
           "assess_from_viewpoint", "load_scan"]

logger = logging.getLogger(__name__)

JobState = Literal["queued", "running", "done", "failed"]
_WORKER_NICENESS = 15
_SUFFIXES = frozenset({".pcd", ".ply", ".xyz", ".csv", ".npy"})
_NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,100}$")
_PATH = re.compile(r"(?:[A-Za-z]:)?(?:[\\/][^\s\\/'\":,;()]+)+[\\/]?")
_MAX_JOBS_KEPT = 100


class ScannerBusyError(RuntimeError):
    """Every scoring worker is busy and the queue is full; nothing was stored."""


def _without_paths(text: str, path: Path, name: str) -> str:
    """``text`` with the upload's path shown as the scan's name and any other absolute path
    cut to its last part (an error must not tell an outsider how the server is laid out)."""
    text = text.replace(str(path), name)
    return _PATH.sub(lambda m: m.group(0).rstrip("/\\").replace("\\", "/").rsplit("/", 1)[-1],
                     text)


@dataclass(frozen=True)
class ScoredMap:
    """A scored terrain: candidate points [m, scan frame], their score [%] and graspability,
    and the graspable clusters' centroids ``clusters_m`` (C, 3) [m, scan frame], largest first."""

    name: str
    points_m: NDArray[np.float32]
    score: NDArray[np.float32]
    graspable: NDArray[np.bool_]
    seconds: dict[str, float]
    voxel_size_m: float
    clusters_m: NDArray[np.float32] = field(
        default_factory=lambda: np.zeros((0, 3), dtype=np.float32))


@dataclass
class TerrainJob:
    """One scoring job and where it is."""

    job_id: str
    name: str
    state: JobState = "queued"
    progress: float = 0.0
    message: str = ""
    created_s: float = field(default_factory=time.time)
    finished_s: float | None = None
    result: ScoredMap | None = None

    def summary(self) -> dict[str, Any]:
        """The job as JSON for the REST API."""
        out: dict[str, Any] = {"job_id": self.job_id, "name": self.name, "state": self.state,
                               "progress": round(self.progress, 4), "message": self.message,
                               "created_s": self.created_s, "finished_s": self.finished_s}
        if self.result is not None:
            out.update(points=int(self.result.points_m.shape[0]),
                       graspable=int(self.result.graspable.sum()), seconds=self.result.seconds)
        return out


def assess_from_viewpoint(points_m: NDArray[np.floating[Any]], gripper_name: str,
                          viewpoint_m: NDArray[np.floating[Any]] | None,
                          progress: graspability.ProgressCallback | None = None) -> Any:
    """``graspability.assess`` of a scan taken from ``viewpoint_m`` [m, scan frame], with the
    gripper's preset settings: the plane normal faces the scanner (a scan stored in the world
    frame, such as the synthetic field or a PCD with a VIEWPOINT, has its sensor elsewhere than
    the origin). Every ``*_input`` point stays in the scan's own frame."""
    gripper = graspability.load_gripper(gripper_name)
    settings = graspability.load_matching_settings(gripper_name)
    return graspability.assess(np.asarray(points_m, dtype=np.float32), gripper, settings,
                               viewpoint=viewpoint_m, progress=progress)


def load_scan(path: str | Path) -> tuple[NDArray[np.float32], NDArray[np.float64] | None]:
    """A scan file's points and its scanner position (a PCD's ``VIEWPOINT``; ``None`` for
    other formats)."""
    points = graspability.load_point_cloud(path)
    viewpoint = graspability.read_pcd_viewpoint(path) \
        if Path(path).suffix.lower() == ".pcd" else None
    return points, viewpoint


def _score_in_worker(path: str, gripper_name: str, out: Any) -> None:
    """Worker-process entry: load, assess, send progress and the arrays back over ``out``.

    The worker lowers its own priority first: on a robot's small computer the control loop and
    the telemetry must win the CPU, the map can wait.
    """
    try:
        os.nice(_WORKER_NICENESS)
        if path.endswith(".npy"):
            points, viewpoint = np.load(path).astype(np.float32), None
        else:
            points, viewpoint = load_scan(path)
        out.put(("points", points))
        out.put(("progress", 0.05, f"{points.shape[0]} points loaded"))

        def progress(stage: str, index: int, total: int) -> None:
            out.put(("progress", 0.05 + 0.9 * index / max(1, total), stage))

        scored = assess_from_viewpoint(points, gripper_name, viewpoint, progress)
        out.put(("done", np.asarray(scored.points_input, dtype=np.float32),
                 np.asarray(scored.score_float, dtype=np.float32),
                 np.asarray(scored.graspable, dtype=bool), dict(scored.seconds),
                 float(scored.voxel_size),
                 np.asarray(scored.clusters_input, dtype=np.float32).reshape(-1, 3)))
    except Exception as exc:  # sent to the parent, which reports it on the job
        out.put(("failed", f"{type(exc).__name__}: {exc}"))


class TerrainService:
    """Uploaded scans, their scoring jobs (a bounded pool and queue) and the latest map.

    Parameters
    ----------
    upload_dir : where uploaded scans are stored (0600) for the worker to read.
    gripper : gripper preset the scans are scored for.
    recorder : the session recorder (terrain and scores go into the session file), or ``None``.
    workers : scoring processes at once (1 or 2).
    max_queued : jobs that may wait for a worker.
    """

    def __init__(self, upload_dir: Path, gripper: str, recorder: SessionRecorder | None, *,
                 workers: int = 1, max_queued: int = 4) -> None:
        self._upload_dir = Path(upload_dir)
        self._gripper = gripper
        self._recorder = recorder
        self._workers_max = workers
        self._max_queued = max_queued
        self._jobs: dict[str, TerrainJob] = {}
        self._lock = threading.Lock()
        self._running: dict[str, tuple[mp.process.BaseProcess, threading.Thread]] = {}
        self._queue: collections.deque[tuple[TerrainJob, Path]] = collections.deque()
        self._reserved = 0
        self._closed = False
        self._map_cache: tuple[ScoredMap, int, bytes] | None = None
        self._map_lock = threading.Lock()
        self.latest: ScoredMap | None = None

    def jobs(self) -> list[TerrainJob]:
        """Every job kept (the latest :data:`_MAX_JOBS_KEPT`), oldest first."""
        with self._lock:
            return list(self._jobs.values())

    def job(self, job_id: str) -> TerrainJob:
        """One job; ``KeyError`` naming the id if there is none."""
        with self._lock:
            if job_id not in self._jobs:
                raise KeyError(f"no terrain job {job_id[:40]!r}")
            return self._jobs[job_id]

    def _load(self) -> int:
        return len(self._running) + len(self._queue) + self._reserved

    def check_room(self) -> None:
        """Raise :class:`ScannerBusyError` unless a new job could start or wait."""
        with self._lock:
            if self._closed or self._load() >= self._workers_max + self._max_queued:
                raise ScannerBusyError(
                    f"busy: {len(self._running)} scan(s) scoring and {len(self._queue)} "
                    f"waiting (at most {self._workers_max} + {self._max_queued}); "
                    "try again when one is done")

    def new_upload(self, filename: str) -> Path:
        """A fresh path to store an upload named ``filename`` at; ``ValueError`` for a name
        that is not a plain scan name."""
        if not _NAME.match(filename) or Path(filename).suffix.lower() not in _SUFFIXES:
            raise ValueError(f"filename {filename[:100]!r} must be a plain name ending in one "
                             f"of {', '.join(sorted(_SUFFIXES))}")
        self._upload_dir.mkdir(mode=0o700, parents=True, exist_ok=True)
        return self._upload_dir / f"{uuid.uuid4().hex[:10]}-{filename}"

    def submit_file(self, filename: str, path: Path, size: int) -> TerrainJob:
        """Score the stored upload at ``path`` (it is deleted when the job ends); raises
        ``ValueError`` for an empty upload, :class:`ScannerBusyError` when full."""
        if size <= 0:
            raise ValueError("the uploaded scan is empty")
        self.check_room()
        job = TerrainJob(job_id=uuid.uuid4().hex[:10], name=filename)
        with self._lock:
            self._jobs[job.job_id] = job
            while len(self._jobs) > _MAX_JOBS_KEPT:
                oldest = next(iter(self._jobs))
                if self._jobs[oldest].state in ("queued", "running"):
                    break
                del self._jobs[oldest]
            self._queue.append((job, path))
        self._start_next()
        return job

    def submit_scan(self, filename: str, data: bytes) -> TerrainJob:
        """Store ``data`` as an upload and score it (scripts and tests; the route streams)."""
        if not data:
            raise ValueError("the uploaded scan is empty")
        self.check_room()
        path = self.new_upload(filename)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        with os.fdopen(fd, "wb") as out:
            out.write(data)
        try:
            return self.submit_file(filename, path, len(data))
        except Exception:
            path.unlink(missing_ok=True)
            raise

    def wait(self, job_id: str, timeout_s: float) -> TerrainJob:
        """Block until the job ends or ``timeout_s`` passes (for scripts and tests)."""
        deadline = time.monotonic() + timeout_s
        job = self.job(job_id)
        while job.state in {"queued", "running"} and time.monotonic() < deadline:
            time.sleep(0.02)
        return job

    def map_json(self, scored: ScoredMap, max_points: int) -> bytes:
        """The map as JSON bytes, thinned to at most ``max_points``; built once per map and
        stride (the last one is kept), so repeated requests cost no CPU."""
        step = max(1, -(-scored.points_m.shape[0] // max_points))
        with self._map_lock:
            cached = self._map_cache
            if cached is not None and cached[0] is scored and cached[1] == step:
                return cached[2]
            body = json.dumps({
                "name": scored.name,
                "points": int(scored.points_m.shape[0]),
                "stride": step,
                "voxel_size_m": scored.voxel_size_m,
                "points_m": scored.points_m[::step].round(5).tolist(),
                "score": scored.score[::step].round(3).tolist(),
                "graspable": scored.graspable[::step].tolist(),
                "clusters_m": scored.clusters_m.round(5).tolist(),
                "seconds": scored.seconds,
            }, separators=(",", ":")).encode()
            self._map_cache = (scored, step, body)
            return body

    def close(self) -> None:
        """Stop running workers (their jobs fail), fail the queued jobs, join everything."""
        with self._lock:
            self._closed = True
            queued = list(self._queue)
            self._queue.clear()
            running = list(self._running.values())
        for job, path in queued:
            job.state, job.message = "failed", "the server stopped"
            path.unlink(missing_ok=True)
        for process, thread in running:
            if process.is_alive():
                process.terminate()
            process.join(timeout=5.0)
            thread.join(timeout=5.0)

    def _start_next(self) -> None:
        while True:
            with self._lock:
                if self._closed or not self._queue or len(self._running) >= self._workers_max:
                    return
                job, path = self._queue.popleft()
                self._reserved += 1
            try:
                self._start(job, path)
            finally:
                with self._lock:
                    self._reserved -= 1

    def _start(self, job: TerrainJob, path: Path) -> None:
        context = mp.get_context("spawn")
        out: Any = context.Queue()
        process = context.Process(target=_score_in_worker, args=(str(path), self._gripper, out),
                                  name=f"score-{job.job_id}", daemon=True)
        try:
            process.start()
        except Exception as exc:
            job.state, job.message = "failed", f"the worker did not start: {type(exc).__name__}"
            path.unlink(missing_ok=True)
            return
        job.state = "running"
        thread = threading.Thread(target=self._monitor, args=(job, path, process, out),
                                  name=f"score-monitor-{job.job_id}", daemon=True)
        with self._lock:
            self._running[job.job_id] = (process, thread)
        thread.start()
        logger.info("scoring %s in worker pid %s", job.name, process.pid)

    def _monitor(self, job: TerrainJob, path: Path, process: mp.process.BaseProcess,
                 out: Any) -> None:
        try:
            self._follow(job, path, process, out)
        finally:
            job.finished_s = time.time()
            process.join(timeout=5.0)
            if process.is_alive():  # it sent its result but will not end: no zombie is left
                process.kill()
                process.join(timeout=5.0)
            path.unlink(missing_ok=True)
            with self._lock:
                self._running.pop(job.job_id, None)
            logger.info("terrain job %s %s: %s", job.job_id, job.state, job.message)
            self._start_next()

    def _follow(self, job: TerrainJob, path: Path, process: mp.process.BaseProcess,
                out: Any) -> None:
        while True:
            try:
                item = out.get(timeout=0.2)
            except queue.Empty:
                if not process.is_alive():
                    job.state, job.message = "failed", f"worker exited ({process.exitcode})"
                    return
                continue
            if item[0] == "points":
                self._record_points(job.name, item[1])
            elif item[0] == "progress":
                job.progress = float(item[1])
                job.message = _without_paths(str(item[2]), path, job.name)
            elif item[0] == "failed":
                job.state = "failed"
                job.message = _without_paths(str(item[1]), path, job.name)
                return
            else:
                _, points, score, graspable, seconds, voxel, clusters = item
                job.result = ScoredMap(job.name, points, score, graspable, seconds, voxel,
                                       clusters)
                job.state, job.progress, job.message = "done", 1.0, "scored"
                self.latest = job.result
                self._record(job.result)
                return

    def _record_points(self, name: str, points: NDArray[np.float32]) -> None:
        if self._recorder is not None:
            self._recorder.log("/terrain/points", point_cloud_message(points))
            self._recorder.log("/terrain/summary", {"name": name, "scan_points": len(points)})

    def _record(self, scored: ScoredMap) -> None:
        if self._recorder is None:
            return
        self._recorder.log("/terrain/scores", point_cloud_message(
            scored.points_m, fields={"score": scored.score,
                                     "graspable": scored.graspable.astype(np.float32)}))
        self._recorder.log("/terrain/summary", {
            "name": scored.name, "points": int(scored.points_m.shape[0]),
            "graspable": int(scored.graspable.sum()), "seconds": scored.seconds,
            "voxel_size_m": scored.voxel_size_m,
            "clusters_m": scored.clusters_m.round(5).tolist()})
