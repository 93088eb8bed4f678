"""One router per resource."""

from refbike.service.routers import auth, bicycles, designs, devices, gain_tables, jobs, trials, users

ROUTERS = [auth.router, users.router, bicycles.router, designs.router, gain_tables.router, devices.router,
           trials.router, jobs.router]
from refbike.service.routers import plots  # noqa: E402  (the numbers behind the browser UI's plots)
ROUTERS.append(plots.router)
from refbike.service.routers import windows  # noqa: E402  (adjusted analysis windows kept per trial)
ROUTERS.append(windows.router)
from refbike.service.routers import recordings  # noqa: E402  (trial recordings from a device)
ROUTERS.append(recordings.router)
