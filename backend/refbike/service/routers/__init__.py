"""One router per resource; the app factory includes :data:`ROUTERS` (nothing else imports a router)."""

from refbike.service.routers import (
    auth,
    bicycles,
    design_preview,
    design_theory,
    designs,
    devices,
    diagnosis_runs,
    gain_tables,
    jobs,
    recordings,
    trial_review,
    trials,
    users,
    windows,
)

ROUTERS = [auth.router, users.router, bicycles.router, designs.router, gain_tables.router, devices.router,
           trials.router, jobs.router, design_preview.router, design_theory.router, trial_review.router, windows.router,
           recordings.router, diagnosis_runs.router]
