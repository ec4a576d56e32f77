"""``/api/terrain``: upload a scan, follow its scoring job, get the graspability map.

Bounded before the work: an upload is refused (413) from its ``Content-Length`` or, streamed,
the moment it passes ``max_upload_bytes`` (it goes to a 0600 file as it comes, never whole into
memory), and within ``upload_timeout_s``; a full scoring queue answers 503 "busy" before the
body is read; a map carries at most ``max_map_points`` points, and its JSON is built once per
map and stride and then served from memory (a flood of map requests costs no CPU).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, status
from fastapi.responses import Response

from app.server._deps import AuthorizedDep, SettingsDep, TerrainDep
from app.server._models import TerrainJobSummary, TerrainMapResponse, error_responses
from app.server._terrain import ScannerBusyError, TerrainJob, TerrainService

__all__ = ["router"]

router = APIRouter(prefix="/api/terrain", tags=["terrain"])

UPLOAD_TIMEOUT_S = 120.0
"""Longest an upload may take to arrive [s] (a trickling client holds no slot forever)."""


def _job_or_404(terrain: TerrainService, job_id: str) -> TerrainJob:
    try:
        return terrain.job(job_id)
    except KeyError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc.args[0])) from None


def _checked(max_points: int | None, settings: SettingsDep) -> int:
    if max_points is None:
        return min(200_000, settings.max_map_points)
    if max_points > settings.max_map_points:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT,
                            detail=f"max_points must be at most {settings.max_map_points}")
    return max_points


def _too_large(limit: int) -> HTTPException:
    return HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE,
                         detail=f"scan larger than {limit} bytes")


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=TerrainJobSummary,
             responses=error_responses(401, 408, 413, 422, 429, 503), openapi_extra={
                 "requestBody": {
                     "required": True, "description": "The scan file's bytes (.pcd, .ply, .xyz, "
                     ".csv or .npy, as ``filename`` says).",
                     "content": {"application/octet-stream": {"schema": {"type": "string",
                                                                         "format": "binary"}}}}})
async def upload_scan(request: Request, terrain: TerrainDep, settings: SettingsDep,
                      _: AuthorizedDep,
                      filename: Annotated[str, Query(max_length=100)]) -> dict[str, Any]:
    """Store the request body as a scan named ``filename`` and start (or queue) scoring it."""
    limit = settings.max_upload_bytes
    declared = request.headers.get("content-length")
    if declared is not None and (not declared.isdigit() or int(declared) > limit):
        raise _too_large(limit)
    try:
        terrain.check_room()
        path = terrain.new_upload(filename)
    except ScannerBusyError as exc:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=str(exc),
                            headers={"Retry-After": "10"}) from None
    except ValueError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from None
    keep = False
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        with os.fdopen(fd, "wb") as out:
            received = 0
            async with asyncio.timeout(UPLOAD_TIMEOUT_S):
                async for chunk in request.stream():
                    received += len(chunk)
                    if received > limit:
                        raise _too_large(limit)
                    out.write(chunk)
        try:
            job = terrain.submit_file(filename, path, received)
        except ScannerBusyError as exc:
            raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=str(exc),
                                headers={"Retry-After": "10"}) from None
        except ValueError as exc:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from None
        keep = True
    except TimeoutError:
        raise HTTPException(status.HTTP_408_REQUEST_TIMEOUT,
                            detail=f"the scan did not arrive in {UPLOAD_TIMEOUT_S:g} s") from None
    finally:
        if not keep:
            with contextlib.suppress(OSError):
                path.unlink()
    return job.summary()


@router.get("/jobs", response_model=list[TerrainJobSummary])
def list_jobs(terrain: TerrainDep) -> list[dict[str, Any]]:
    """Every scoring job of this session (the latest ones, bounded)."""
    return [job.summary() for job in terrain.jobs()]


@router.get("/jobs/{job_id}", response_model=TerrainJobSummary, responses=error_responses(404))
def job_status(job_id: str, terrain: TerrainDep) -> dict[str, Any]:
    """One job's state and progress (0..1)."""
    return _job_or_404(terrain, job_id).summary()


@router.get("/jobs/{job_id}/map", response_class=Response,
            responses={200: {"model": TerrainMapResponse}, **error_responses(404, 409, 422)})
def job_map(job_id: str, terrain: TerrainDep, settings: SettingsDep,
            max_points: Annotated[int | None, Query(ge=1)] = None) -> Response:
    """The graspability map a finished job produced (thinned to ``max_points``)."""
    max_points = _checked(max_points, settings)
    job = _job_or_404(terrain, job_id)
    if job.result is None:
        raise HTTPException(status.HTTP_409_CONFLICT,
                            detail=f"job {job_id} is {job.state}: {job.message}")
    return Response(terrain.map_json(job.result, max_points), media_type="application/json")


@router.get("/map", response_class=Response,
            responses={200: {"model": TerrainMapResponse}, **error_responses(404, 422)})
def latest_map(terrain: TerrainDep, settings: SettingsDep,
               max_points: Annotated[int | None, Query(ge=1)] = None) -> Response:
    """The latest scored map (the simulated wall's at start, or the last upload's)."""
    max_points = _checked(max_points, settings)
    latest = terrain.latest
    if latest is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail="no terrain has been scored yet")
    return Response(terrain.map_json(latest, max_points), media_type="application/json")
