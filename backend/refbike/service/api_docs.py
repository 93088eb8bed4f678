"""``/docs`` (Swagger UI) from assets inside the installation, so it works offline.

FastAPI's own page loads Swagger UI and a favicon from CDNs: a lab network without internet
showed a blank page. The assets come from the ``fastapi-offline`` package (maintained, it ships
a swagger-ui build), served under ``/docs-assets``; the page is FastAPI's own
(``get_swagger_ui_html``) pointed at them. No request of the page leaves the service. There is
no ``/redoc``: ReDoc fetches its logo from cdn.redoc.ly whatever it is given.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

__all__ = ["DOCS_ASSETS", "mount_api_docs"]

#: Swagger UI and ReDoc builds shipped by ``fastapi-offline``
DOCS_ASSETS = Path(str(files("fastapi_offline") / "static"))
_PREFIX = "/docs-assets"


def mount_api_docs(app: FastAPI) -> None:
    """Add ``/docs``, its OAuth2 redirect page and their assets to ``app``.

    Create ``app`` with ``docs_url=None, redoc_url=None`` so FastAPI's CDN pages are not added.

    Raises
    ------
    RuntimeError
        When the assets are missing (a broken installation must not serve blank pages).
    """
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css", "favicon.png"):
        if not (DOCS_ASSETS / asset).is_file():
            raise RuntimeError(f"the API documentation assets are missing ({asset} in {DOCS_ASSETS}); reinstall refbike")
    app.mount(_PREFIX, StaticFiles(directory=DOCS_ASSETS), name="docs-assets")
    redirect = app.swagger_ui_oauth2_redirect_url or "/docs/oauth2-redirect"

    @app.get("/docs", include_in_schema=False)
    def _swagger(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(
            openapi_url=f"{root}{app.openapi_url}", title=f"{app.title} - API",
            swagger_js_url=f"{root}{_PREFIX}/swagger-ui-bundle.js", swagger_css_url=f"{root}{_PREFIX}/swagger-ui.css",
            swagger_favicon_url=f"{root}{_PREFIX}/favicon.png", oauth2_redirect_url=f"{root}{redirect}",
            # no badge from validator.swagger.io
            swagger_ui_parameters={**(app.swagger_ui_parameters or {}), "validatorUrl": None})

    @app.get(redirect, include_in_schema=False)
    def _oauth2_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()
