"""``/api/terrain``: upload a scan, follow its scoring job, get the graspability map."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, status

from app.server._deps import AuthorizedDep, SettingsDep, TerrainDep
from app.server._models import TerrainJobSummary, TerrainMapResponse, error_responses
from app.server._terrain import ScoredMap, TerrainJob, TerrainService

__all__ = ["router"]

router = APIRouter(prefix="/api/terrain", tags=["terrain"])


def _map_json(scored: ScoredMap, max_points: int) -> dict[str, Any]:
    step = max(1, -(-scored.points_m.shape[0] // max_points))
    return {
        "name": scored.name,
        "points": int(scored.points_m.shape[0]),
        "stride": step,
        "voxel_size_m": scored.voxel_size_m,
        "points_m": scored.points_m[::step].round(5).tolist(),
        "score": scored.score[::step].round(3).tolist(),
        "graspable": scored.graspable[::step].tolist(),
        "clusters_m": scored.clusters_m.round(5).tolist(),
        "seconds": scored.seconds,
    }


def _job_or_404(terrain: TerrainService, job_id: str) -> TerrainJob:
    try:
        return terrain.job(job_id)
    except KeyError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc.args[0])) from None


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=TerrainJobSummary,
             responses=error_responses(401, 413, 422), openapi_extra={"requestBody": {
                 "required": True, "description": "The scan file's bytes (.pcd, .ply, .xyz, "
                 ".csv or .npy, as ``filename`` says).",
                 "content": {"application/octet-stream": {"schema": {"type": "string",
                                                                     "format": "binary"}}}}})
async def upload_scan(request: Request, terrain: TerrainDep, settings: SettingsDep,
                      _: AuthorizedDep,
                      filename: Annotated[str, Query(max_length=100)]) -> dict[str, Any]:
    """Store the request body as a scan named ``filename`` and start scoring it."""
    data = await request.body()
    if len(data) > settings.max_upload_bytes:
        raise HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE,
                            detail=f"scan larger than {settings.max_upload_bytes} bytes")
    try:
        job = terrain.submit_scan(filename, data)
    except ValueError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from None
    return job.summary()


@router.get("/jobs", response_model=list[TerrainJobSummary])
def list_jobs(terrain: TerrainDep) -> list[dict[str, Any]]:
    """Every scoring job of this session."""
    return [job.summary() for job in terrain.jobs()]


@router.get("/jobs/{job_id}", response_model=TerrainJobSummary, responses=error_responses(404))
def job_status(job_id: str, terrain: TerrainDep) -> dict[str, Any]:
    """One job's state and progress (0..1)."""
    return _job_or_404(terrain, job_id).summary()


@router.get("/jobs/{job_id}/map", response_model=TerrainMapResponse,
            responses=error_responses(404, 409, 422))
def job_map(job_id: str, terrain: TerrainDep,
            max_points: Annotated[int, Query(ge=1, le=2_000_000)] = 200_000) -> dict[str, Any]:
    """The graspability map a finished job produced (thinned to ``max_points``)."""
    job = _job_or_404(terrain, job_id)
    if job.result is None:
        raise HTTPException(status.HTTP_409_CONFLICT,
                            detail=f"job {job_id} is {job.state}: {job.message}")
    return _map_json(job.result, max_points)


@router.get("/map", response_model=TerrainMapResponse, responses=error_responses(404, 422))
def latest_map(terrain: TerrainDep,
               max_points: Annotated[int, Query(ge=1, le=2_000_000)] = 200_000) -> dict[str, Any]:
    """The latest scored map (the simulated wall's at start, or the last upload's)."""
    if terrain.latest is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail="no terrain has been scored yet")
    return _map_json(terrain.latest, max_points)
