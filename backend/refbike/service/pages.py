"""Serve the browser UI: ``frontend/`` (static ES modules, no build step) and the vendored plotly.js.

Only ``/`` (the single page), ``/js``, ``/css`` and ``/vendor/plotly.min.js`` are added, so no
catch-all route shadows ``/api`` (unknown API paths keep answering with problem documents).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles

__all__ = ["FRONTEND_DIR", "plotly_js_path", "mount_frontend"]

#: ``frontend/``, shipped inside the package (``refbike/frontend`` links to the top-level folder)
FRONTEND_DIR = Path(str(files("refbike") / "frontend"))


def plotly_js_path() -> Path | None:
    """``plotly.min.js`` shipped by the python ``plotly`` package (``plotly/package_data``), if installed."""
    try:
        import plotly
    except ImportError:  # pragma: no cover - plotly is a dependency
        return None
    path = Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"
    return path if path.exists() else None


def mount_frontend(app: FastAPI, folder: Path = FRONTEND_DIR) -> None:
    """Add the UI routes to ``app``.

    Raises
    ------
    RuntimeError
        When ``folder`` has no ``index.html``: a service without its pages must not start quietly.
    """
    index = folder / "index.html"
    if not index.is_file():
        raise RuntimeError(f"the browser UI is missing (no index.html in {folder}); reinstall refbike")
    no_store = {"Cache-Control": "no-cache"}

    @app.get("/", include_in_schema=False)
    def _index() -> FileResponse:
        return FileResponse(index, media_type="text/html", headers=no_store)

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def _plotly() -> Response:
        path = plotly_js_path()
        if path is None:
            return Response("plotly is not installed", status_code=404, media_type="text/plain")
        return FileResponse(path, media_type="text/javascript", headers={"Cache-Control": "max-age=86400"})

    for sub in ("js", "css"):
        if (folder / sub).is_dir():
            app.mount(f"/{sub}", StaticFiles(directory=folder / sub), name=f"frontend-{sub}")
