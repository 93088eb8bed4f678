"""The FastAPI application factory."""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from sqlalchemy import text

from refbike.service.api_docs import mount_api_docs
from refbike.service.db import make_engine, make_sessionmaker
from refbike.service.eigen_cache import EigenCache
from refbike.service.jobs.worker import Worker
from refbike.service.pages import mount_frontend
from refbike.service.problems import PROBLEM_RESPONSES, ProblemModel, install_problem_handlers, problem_response
from refbike.service.routers import ROUTERS
from refbike.service.settings import Settings
from refbike.store.repositories import NotFound

__all__ = ["create_app", "create_app_from_env", "API_PREFIX"]

API_PREFIX = "/api"
log = logging.getLogger("refbike.service")


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application for ``settings`` (default: from the environment).

    The schema is not created here: run ``alembic upgrade head`` (``refbike serve`` does it).
    """
    settings = settings or Settings()
    from device_bridge import url_policy

    url_policy.configure(settings.device_url_policy())  # the bridge checks every open against it
    engine = make_engine(settings.sqlalchemy_url)
    sessions = make_sessionmaker(engine)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        worker = None
        if settings.jobs_in_process:
            worker = Worker(sessions, settings.jobs_threads, settings.jobs_poll_seconds, settings=settings)
            worker.start()
        app.state.worker = worker
        # everything imported so far lives as long as the process: keep it out of the cyclic
        # collector, whose full passes over it otherwise add tens of ms to random requests
        gc.collect()
        gc.freeze()
        # a request allocates ~10^4 short-lived containers: collect the young generation every
        # 20 000 allocations instead of every 700 (its cost grows with live objects, not with them)
        gc.set_threshold(20_000, 20, 20)
        try:
            yield
        finally:
            if worker is not None:
                worker.stop()
            engine.dispose()

    app = FastAPI(
        title="RefBike",
        version="0.1.0",
        summary="Model matching for a steer-by-wire bicycle: parameter sets, reference designs, gain tables, devices, trials and diagnosis.",
        description=(
            "Authenticate with `POST /api/auth/login` (browser session cookie; send the returned CSRF token in "
            "`X-CSRF-Token` on unsafe requests) or with `Authorization: Bearer <token>` from `POST /api/auth/tokens`. "
            "Errors are RFC 9457 problem documents (`application/problem+json`) whose `field` names the field at fault. "
            "Saving over an outdated revision answers 409 with the current revision in `current`."
        ),
        lifespan=lifespan,
        responses={422: PROBLEM_RESPONSES[422]},
        docs_url=None, redoc_url=None,  # FastAPI's pages load from CDNs: api_docs serves local ones
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessionmaker = sessions
    app.state.eigen_cache = EigenCache(settings.eigen_cache_bytes)  # eigenvalues of immutable revisions
    install_problem_handlers(app)
    from refbike.service.security_headers import install_middleware

    install_middleware(app, settings)  # body limits, the docs behind login, security headers

    @app.exception_handler(NotFound)
    async def _not_found(_: Request, exc: NotFound) -> JSONResponse:
        return problem_response(404, "Not found", str(exc), exc.field)

    @app.get("/api/health", tags=["meta"], summary="Liveness and database check")
    def health() -> dict[str, str]:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        return {"status": "ok"}

    for router in ROUTERS:
        app.include_router(router, prefix=API_PREFIX, responses=PROBLEM_RESPONSES)
    mount_frontend(app)
    mount_api_docs(app)

    # make the problem schema part of the document even where no route references it directly
    original = app.openapi

    def openapi() -> dict:
        if app.openapi_schema:
            return app.openapi_schema
        schema = original()
        schema.setdefault("components", {}).setdefault("schemas", {})["ProblemModel"] = ProblemModel.model_json_schema()
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


def create_app_from_env() -> FastAPI:
    """Factory for ``uvicorn --factory refbike.service.app:create_app_from_env`` (settings from the environment)."""
    settings = Settings()
    logging.basicConfig(level=settings.log_level.upper())
    return create_app(settings)
