"""The device-URL allow-list of the service (``device_bridge.url_policy``, from the settings)."""

from __future__ import annotations

from refbike.service.errors import Invalid
from refbike.service.settings import Settings

__all__ = ["check_device_url"]


def check_device_url(settings: Settings, url: str, field: str = "serial_url") -> str:
    """``url`` if the settings' policy allows it, else :class:`Invalid` (422) naming ``field``.

    The bridge checks again at every open, so a URL stored before the policy tightened, or
    written to the database by other means, is refused there too.
    """
    from device_bridge.url_policy import DeviceUrlRefused

    try:
        return settings.device_url_policy().check(url)
    except DeviceUrlRefused as exc:
        raise Invalid(f"{field}: {exc.reason}", field, "Device URL refused") from None
