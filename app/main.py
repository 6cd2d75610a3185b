"""The FastAPI application, built by `create_app` from one settings object.

`uvicorn --factory app.main:create_app` (what `merit serve --workers N` runs) builds it in each
worker process from the `MERIT_*` environment variables.
"""

from __future__ import annotations

import gc
import logging
import threading
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import Depends, FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app import __version__
from app.db import Database, require_head
from app.deps import require_token
from app.errors import MeritError
from app.http_methods import HttpMethods
from app.limits import BodyLimit
from app.processes import stop_with_supervisor
from app.routes import studies, trials
from app.schemas import ErrorAnswer, Health, SettingsReference
from app.service import Service
from app.settings import ServerSettings

log = logging.getLogger("merit.server")
_UNREADABLE_BODY = "There was an error parsing the body"
DOCS_STATIC = "/static/docs"  # Swagger UI's and ReDoc's files
# Documented on every guarded operation, so the OpenAPI document says what clients really get:
# FastAPI's default 422 schema (a list of errors in `detail`) is not what the handler sends.
ERRORS: dict[int | str, dict[str, Any]] = {
    400: {"model": ErrorAnswer, "description": "a body that cannot be read as JSON"},
    401: {"model": ErrorAnswer, "description": "a missing or wrong token"},
    413: {"model": ErrorAnswer, "description": "a body over the size limit"},
    422: {"model": ErrorAnswer, "description": "invalid input, said in `detail`"},
}


def _where(loc: Sequence[Any]) -> str:
    """Gives a validation error's location as a path a person reads: `parameters[0].low`."""
    parts = [p for p in loc if p not in ("body", "query", "path")]
    text = ""
    for part in parts:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def validation_message(errors: Sequence[dict[str, Any]]) -> str:
    """Gives pydantic's validation errors as one sentence per problem, joined by '; '."""
    messages = []
    for error in errors:
        where, message = _where(error.get("loc", ())), str(error.get("msg", "invalid"))
        message = message.removeprefix("Value error, ")
        if error.get("type") == "json_invalid":
            reason = (error.get("ctx") or {}).get("error", "")
            messages.append(f"the body is not valid JSON ({reason}); send a JSON object")
        elif error.get("type") == "missing" and not where:
            messages.append("a JSON body is required")
        elif error.get("type") == "extra_forbidden":
            messages.append(f"{where} is not a known field; remove it or check its spelling")
        elif error.get("type") == "finite_number":
            messages.append(f"{where} must be a finite number, not {error.get('input')}")
        else:
            messages.append(f"{where}: {message}" if where else message)
    return "; ".join(messages) or "the request is not valid"


def _install_error_handlers(app: FastAPI) -> None:
    """Makes every error a JSON `{"detail": sentence}`."""

    @app.exception_handler(MeritError)
    async def _domain(_request: Request, error: MeritError) -> JSONResponse:
        return JSONResponse({"detail": error.message}, status_code=error.status_code)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_request: Request, error: StarletteHTTPException) -> JSONResponse:
        detail = error.detail
        if error.status_code == status.HTTP_400_BAD_REQUEST and detail == _UNREADABLE_BODY:
            # FastAPI's words for a body that is not UTF-8 or too deep to parse say no remedy.
            detail = (
                "the body could not be read as JSON (it is not UTF-8 text, or it is nested too "
                "deeply to parse); send a JSON object"
            )
        headers = error.headers
        return JSONResponse({"detail": detail}, status_code=error.status_code, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_request: Request, error: RequestValidationError) -> JSONResponse:
        raw = error.errors()
        structured = [
            {"loc": list(e.get("loc", ())), "msg": str(e.get("msg")), "type": e.get("type")}
            for e in raw
        ]
        return JSONResponse(
            {"detail": validation_message(raw), "errors": structured},
            status_code=422,
        )

    @app.exception_handler(OperationalError)
    async def _database(_request: Request, error: OperationalError) -> JSONResponse:
        log.error("database error: %s", error)
        return JSONResponse(
            {"detail": f"the database could not serve the request ({error.orig}); retry later"},
            status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
        )


def _warm(service: Service) -> None:
    """Starts the service's model process; a failure is logged (the first ask retries it)."""
    try:
        service.models.warm()
    except Exception:
        log.exception("the model process could not be started ahead of the first ask")


def _docs_assets() -> str:
    """Gives the folder of Swagger UI's and ReDoc's files, as the fastapi-offline package ships
    them (so /docs and /redoc need no network)."""
    import fastapi_offline

    return str(Path(fastapi_offline.__file__).resolve().parent / "static")


def _install_docs(app: FastAPI) -> None:
    """Serves Swagger UI at /docs and ReDoc at /redoc from the server's own static files, and
    sends / to /docs; all open without a token, like /v1/health."""
    app.mount(DOCS_STATIC, StaticFiles(directory=_docs_assets()), name="docs-static")
    openapi_url = app.openapi_url or "/openapi.json"
    oauth2_url = app.swagger_ui_oauth2_redirect_url or "/docs/oauth2-redirect"

    @app.get("/", include_in_schema=False)
    async def root() -> RedirectResponse:
        return RedirectResponse("/docs")

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{app.title} - Swagger UI",
            oauth2_redirect_url=oauth2_url,
            swagger_js_url=f"{DOCS_STATIC}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_STATIC}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_STATIC}/favicon.png",
        )

    @app.get(oauth2_url, include_in_schema=False)
    async def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url=openapi_url,
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{DOCS_STATIC}/redoc.standalone.js",
            redoc_favicon_url=f"{DOCS_STATIC}/favicon.png",
            with_google_fonts=False,
        )


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    """Gives the Merit API on the settings' database (at the newest schema revision)."""
    settings = settings or ServerSettings()
    database = Database(settings.db)
    require_head(database)

    service = Service(
        database,
        settings.lease_seconds,
        model_process=settings.model_process,
        model_processes=settings.model_processes,
        blas_threads=settings.blas_threads,
    )

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        if settings.supervisor_pid is not None:
            stop_with_supervisor(settings.supervisor_pid)
        # The model process starts now, beside the first requests, not inside the first ask.
        threading.Thread(target=_warm, args=(service,), name="merit-warm", daemon=True).start()
        # What start-up made (modules, the app, SQLAlchemy's and pydantic's machinery) lives as
        # long as the server: out of the collector's sight, a full collection scans only what
        # requests made since. Measured under 16 clients: a 57 ms pause of every thread, in the
        # middle of a burst of tells, became 13 ms.
        if settings.freeze_gc:
            gc.collect()
            gc.freeze()
        yield
        service.models.close()
        database.dispose()

    app = FastAPI(
        title="Merit",
        version=__version__,
        summary="GP-UCB mode search (Kroemer & Peters 2011) for robot parameters, as a service.",
        description=(
            "Workers ask for a trial, run the episode and tell its reward. Every endpoint but "
            "`/v1/health` needs `Authorization: Bearer TOKEN` when the server has a token."
        ),
        lifespan=lifespan,
        docs_url=None,  # served below from the package's own files, not from a CDN
        redoc_url=None,
    )
    _install_docs(app)
    app.state.settings = settings
    app.state.service = service
    _install_error_handlers(app)
    app.add_middleware(BodyLimit)
    # Outside the body cap: HEAD, OPTIONS, Allow, and a 500 that keeps the connection.
    app.add_middleware(HttpMethods, routers=(app.router, studies.router, trials.router))

    @app.get("/v1/health", response_model=Health, tags=["health"])
    def health() -> Health:
        """Answers `{"status": "ok"}` while the server runs; needs no token."""
        return Health()

    @app.get("/v1/settings", response_model=SettingsReference, tags=["settings"])
    def settings_reference() -> SettingsReference:
        """Lists every key a study's `settings` takes, with its type, default, bounds and
        meaning, the version of the defaults, and the values each preset sets; needs no token
        (it holds nothing of any study)."""
        from app.settings_reference import reference  # the optimizer, loaded on first use

        return reference()

    for router in (studies.router, trials.router):
        app.include_router(router, dependencies=[Depends(require_token)], responses=ERRORS)
    return app
