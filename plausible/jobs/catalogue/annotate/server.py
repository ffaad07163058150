"""The page's web application (FastAPI): the page itself, the dataset's images, stroke files, extract.

Every request, the page and its static files included, must carry the session's token (query
``token=`` or header ``X-Token``); without it the answer is 403 and nothing else. Routes:

| route | what |
| --- | --- |
| ``GET /`` | the page (``static/index.html``) |
| ``GET /static/...`` | its script and style, from the package |
| ``GET /api/images`` | the images, their colour file and annotation counts, where saves go |
| ``GET /api/file/<path>`` | one of the dataset's image files (nothing outside it, no other kind) |
| ``GET /api/depth/<scene>/<im>.png`` | the depth as a colour map (turbo, 2-98th percentile) |
| ``GET /api/strokes/<scene>/<im>`` | the image's annotations for editing |
| ``PUT /api/strokes/<scene>/<im>`` | save them: validated, size-limited, written atomically |
| ``POST /api/extract/<scene>/<im>?index=k`` | run the catalogue worker on annotation k of the sent file |
"""

from __future__ import annotations

import io
import secrets
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from plausible.datasets.bop_io import DatasetError
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.catalogue.annotate import store
from plausible.jobs.catalogue.annotate.preview import Preview
from plausible.pipeline.types import ImageKey

TOKEN_HEADER = "X-Token"
STATIC_DIR = Path(str(resources.files("plausible.jobs.catalogue.annotate") / "static"))


@dataclass(frozen=True)
class AnnotateConfig:
    """Options of one annotation session."""

    dataset: str  # the BOP dataset with rgb/ and depth/ (FORMATS.md)
    strokes_root: str  # where strokes/ is written: the dataset, or OUT
    token: str  # the session's secret; every request must carry it
    split: str = "test"
    seed: int = 0  # the catalogue run's seed that "extract" reproduces (make run-catalogue's default)
    max_upload_bytes: int = store.MAX_UPLOAD_BYTES


def new_token() -> str:
    """A fresh per-session token."""
    return secrets.token_urlsafe(24)


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


async def _read_limited(request: Request, limit: int) -> bytes:
    """The request body, or :class:`store.UploadError` as soon as it passes ``limit`` bytes."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise store.UploadError(f"upload of {declared} bytes is over the limit of {limit} bytes")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise store.UploadError(f"upload is over the limit of {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


def depth_colormap_png(depth_m: np.ndarray) -> bytes:
    """PNG of a depth image as the turbo colour map between its 2nd and 98th percentiles (black: no reading)."""
    from matplotlib import colormaps
    from PIL import Image

    valid = depth_m > 0
    lo, hi = np.percentile(depth_m[valid], [2, 98]) if valid.any() else (0.0, 1.0)
    t = np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1)
    rgb = (colormaps["turbo"](t)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return buf.getvalue()


def create_app(cfg: AnnotateConfig, preview: Preview | None = None) -> FastAPI:
    """The application of one session (``preview``: an existing :class:`Preview` to use, else one is made)."""
    dataset = StrokeDataset(cfg.dataset, cfg.split)
    annotations = store.AnnotationStore(dataset, Path(cfg.strokes_root))
    preview = preview or Preview(str(dataset.root), cfg.split, cfg.seed)
    app = FastAPI(title="plausible annotate", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.preview = preview
    app.state.store = annotations
    _require_token(app, cfg.token)
    _page_routes(app, cfg)
    _dataset_routes(app, cfg, dataset, annotations)
    _stroke_routes(app, cfg, annotations, preview)
    return app


def _require_token(app: FastAPI, token: str) -> None:
    """Refuse (403) every request that carries neither ``token=`` nor the header with the session's token."""

    @app.middleware("http")
    async def require_token(request: Request, call_next):
        given = request.query_params.get("token") or request.headers.get(TOKEN_HEADER) or ""
        if not secrets.compare_digest(given.encode(), token.encode()):
            return Response(
                "403: missing or wrong token; open the URL that `plausible annotate` printed\n",
                status_code=403,
                media_type="text/plain",
            )
        return await call_next(request)


def _page_routes(app: FastAPI, cfg: AnnotateConfig) -> None:
    """``GET /`` (the page, the token written in) and ``/static/...``."""

    @app.get("/", response_class=HTMLResponse)
    def index() -> HTMLResponse:
        html = (STATIC_DIR / "index.html").read_text()
        return HTMLResponse(html.replace("__TOKEN__", cfg.token), headers={"Cache-Control": "no-store"})

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")


def _dataset_routes(
    app: FastAPI, cfg: AnnotateConfig, dataset: StrokeDataset, annotations: store.AnnotationStore
) -> None:
    """``GET /api/images``, ``/api/file/<path>`` and ``/api/depth/<scene>/<im>.png``."""

    @app.get("/api/images")
    def images() -> dict:
        return {
            "dataset": dataset.name,
            "strokes_file_root": str(Path(cfg.strokes_root).resolve()),
            "images": annotations.images(),
            "max_upload_bytes": cfg.max_upload_bytes,
        }

    @app.get("/api/file/{relpath:path}")
    def dataset_file(relpath: str):
        try:
            return FileResponse(store.resolve_dataset_file(dataset.root, relpath))
        except store.PathRefused as e:
            return _error(404, str(e))

    @app.get("/api/depth/{scene_id}/{im_id}.png")
    def depth(scene_id: int, im_id: int):
        try:
            return Response(
                depth_colormap_png(store.depth_of(dataset, ImageKey(scene_id, im_id))), media_type="image/png"
            )
        except DatasetError as e:
            return _error(404, str(e))


def _stroke_routes(app: FastAPI, cfg: AnnotateConfig, annotations: store.AnnotationStore, preview: Preview) -> None:
    """``GET`` and ``PUT /api/strokes/<scene>/<im>`` and ``POST /api/extract/<scene>/<im>?index=k``."""

    @app.get("/api/strokes/{scene_id}/{im_id}")
    def load(scene_id: int, im_id: int):
        key = ImageKey(scene_id, im_id)
        if not annotations.has_image(key):
            return _error(404, f"scene {scene_id} image {im_id}: not an image of the dataset")
        try:
            return annotations.load(key)
        except DatasetError as e:
            return _error(422, f"the existing stroke file cannot be read: {e}")

    @app.put("/api/strokes/{scene_id}/{im_id}")
    async def save(scene_id: int, im_id: int, request: Request):
        key = ImageKey(scene_id, im_id)
        try:
            body = await _read_limited(request, cfg.max_upload_bytes)
            sf = annotations.save(key, body)
        except store.UploadError as e:
            status = 413 if "over the limit" in str(e) else 422
            return _error(status, f"not saved: {e}")
        return {"saved": str(annotations.write_path(key)), "n_annotations": len(sf.annotations)}

    @app.post("/api/extract/{scene_id}/{im_id}")
    async def extract(scene_id: int, im_id: int, index: int, request: Request):
        key = ImageKey(scene_id, im_id)
        try:
            body = await _read_limited(request, cfg.max_upload_bytes)
            sf = store.parse_upload(key, body)
        except store.UploadError as e:
            return _error(413 if "over the limit" in str(e) else 422, f"cannot extract: {e}")
        if not annotations.has_image(key):
            return _error(404, f"scene {scene_id} image {im_id}: not an image of the dataset")
        if not 0 <= index < len(sf.annotations):
            return _error(422, f"cannot extract: no annotation {index} (the file has {len(sf.annotations)})")
        return await run_in_threadpool(preview.extract, sf, index)
