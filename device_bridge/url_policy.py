"""Which pyserial URLs the bridge may open: an allow-list, checked at registration and at every open.

``serial.serial_for_url`` opens far more than serial ports: ``spy://`` and ``?logging=`` write
files, ``hwgrep://`` and ``alt://`` pick other handlers, ``socket://`` reaches any host, and a
plain path opens any file. A lab needs only three kinds of address:

- a serial device path: ``/dev/tty*`` (no further slashes), ``/dev/serial/by-id/*`` and
  ``/dev/serial/by-path/*`` (udev's stable links), ``/dev/pts/N`` (the simulated bike's pty),
  ``COM1``..``COM999``;
- ``socket://HOST:PORT`` and ``rfc2217://HOST:PORT`` to a configured host (loopback by default),
  with nothing else in the URL (no user part, path, query or fragment);
- ``loop://``, only when the policy allows it (tests).

The check is syntactic and never touches the file system, so its refusals say the same whether
or not a path exists. Open errors are reported without the operating system's reason for the same
reason (the reason is logged).
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from device_bridge.errors import LinkError, LinkLost

__all__ = [
    "DEFAULT_HOSTS", "DEFAULT_PATH_PATTERNS", "DeviceUrlRefused", "UrlPolicy", "configure", "active_policy",
    "open_serial",
]

log = logging.getLogger("device_bridge.url_policy")

#: hosts a ``socket://`` or ``rfc2217://`` device may be on unless configured otherwise
DEFAULT_HOSTS: tuple[str, ...] = ("127.0.0.1", "::1", "localhost")
#: serial device paths (full-match regular expressions)
DEFAULT_PATH_PATTERNS: tuple[str, ...] = (
    r"/dev/tty[A-Za-z0-9_]{1,32}",
    r"/dev/serial/by-(?:id|path)/[A-Za-z0-9_:+-][A-Za-z0-9_:.+-]{0,199}",
    r"/dev/pts/[0-9]{1,6}",
    r"COM[1-9][0-9]{0,2}",
)
MAX_URL_LENGTH = 500
_NETWORK = re.compile(r"(?P<scheme>socket|rfc2217)://(?P<host>[A-Za-z0-9.-]{1,253}|\[[0-9A-Fa-f:.]{2,45}\]):(?P<port>[0-9]{1,5})")
_SCHEME = re.compile(r"([A-Za-z][A-Za-z0-9+.-]*)://")
_HOST_PORT = re.compile(r"[A-Za-z0-9.-]+:[0-9]+")


class DeviceUrlRefused(LinkError, ValueError):
    """The URL is not one the policy allows; ``reason`` says why (without touching the target)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class UrlPolicy:
    """The allow-list.

    Parameters
    ----------
    hosts : tuple of str
        Hosts (names or addresses, compared case-insensitively) ``socket://`` and ``rfc2217://``
        devices may be on.
    allow_loop : bool
        Whether ``loop://`` (pyserial's echo port, for tests) is allowed.
    path_patterns : tuple of str
        Full-match regular expressions of allowed device paths.
    """

    hosts: tuple[str, ...] = DEFAULT_HOSTS
    allow_loop: bool = False
    path_patterns: tuple[str, ...] = DEFAULT_PATH_PATTERNS

    def __post_init__(self) -> None:
        object.__setattr__(self, "hosts", tuple(h.strip().strip("[]").lower() for h in self.hosts if h.strip()))
        object.__setattr__(self, "path_patterns", tuple(self.path_patterns))
        object.__setattr__(self, "_compiled", tuple(re.compile(p) for p in self.path_patterns))

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> UrlPolicy:
        """The policy named by ``REFBIKE_DEVICE_HOSTS`` (a JSON list or commas),
        ``REFBIKE_DEVICE_ALLOW_LOOP`` and ``REFBIKE_DEVICE_PATH_PATTERNS`` (the service's settings)."""
        env = os.environ if environ is None else environ
        hosts = _list(env.get("REFBIKE_DEVICE_HOSTS"), DEFAULT_HOSTS)
        patterns = _list(env.get("REFBIKE_DEVICE_PATH_PATTERNS"), DEFAULT_PATH_PATTERNS)
        loop = env.get("REFBIKE_DEVICE_ALLOW_LOOP", "").strip().lower() in ("1", "true", "yes", "on")
        return cls(tuple(hosts), loop, tuple(patterns))

    def check(self, url: Any) -> str:
        """Return ``url`` if the policy allows it, else raise :class:`DeviceUrlRefused`."""
        if not isinstance(url, str):
            raise DeviceUrlRefused("must be a string")
        if not url:
            raise DeviceUrlRefused("is empty")
        if len(url) > MAX_URL_LENGTH:
            raise DeviceUrlRefused(f"is longer than {MAX_URL_LENGTH} characters")
        if not url.isascii() or any(c.isspace() or not c.isprintable() for c in url):
            raise DeviceUrlRefused("contains whitespace, control or non-ASCII characters")
        scheme = _SCHEME.match(url)
        if scheme is not None:
            return self._check_scheme(url, scheme.group(1))
        if "://" in url or url.startswith(("socket:", "rfc2217:", "loop:")):
            raise DeviceUrlRefused("is not a URL of the form scheme://...")
        if any(p.fullmatch(url) for p in self._compiled):  # type: ignore[attr-defined]
            return url
        if _HOST_PORT.fullmatch(url):
            raise DeviceUrlRefused(f"has no scheme: write socket://{url} for a TCP device")
        raise DeviceUrlRefused("is not an allowed serial device path (allowed: /dev/tty*, /dev/serial/by-id/*, "
                               "/dev/serial/by-path/*, /dev/pts/N, COMn) nor a URL with a scheme "
                               "(socket://HOST:PORT, rfc2217://HOST:PORT)")

    def _check_scheme(self, url: str, scheme: str) -> str:
        allowed = "socket://HOST:PORT, rfc2217://HOST:PORT" + (", loop://" if self.allow_loop else "")
        if scheme not in ("socket", "rfc2217", "loop"):
            if scheme.lower() in ("socket", "rfc2217", "loop"):
                raise DeviceUrlRefused(f"scheme {scheme!r} must be written in lower case")
            raise DeviceUrlRefused(f"scheme {scheme!r} is not allowed (allowed: {allowed})")
        if scheme == "loop":
            if not self.allow_loop:
                raise DeviceUrlRefused("loop:// is allowed in tests only (setting device_allow_loop)")
            if url != "loop://":
                raise DeviceUrlRefused("loop:// takes no options")
            return url
        m = _NETWORK.fullmatch(url)
        if m is None:
            raise DeviceUrlRefused(f"must be exactly {scheme}://HOST:PORT (no user, path, query or fragment)")
        port = int(m.group("port"))
        if not 1 <= port <= 65535:
            raise DeviceUrlRefused(f"port {port} is outside 1..65535")
        host = m.group("host").strip("[]").lower()
        if host not in self.hosts:
            raise DeviceUrlRefused(f"host {host!r} is not an allowed device host (setting device_hosts: "
                                   f"{', '.join(self.hosts) or 'none'})")
        return url


def _list(raw: str | None, default: Iterable[str]) -> list[str]:
    if raw is None or not raw.strip():
        return list(default)
    raw = raw.strip()
    if raw.startswith("["):
        value = json.loads(raw)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ValueError("expected a JSON list of strings")
        return value
    return [part.strip() for part in raw.split(",") if part.strip()]


_configured: UrlPolicy | None = None


def configure(policy: UrlPolicy | None) -> None:
    """Set the policy of this process (the service does it from its settings); None: from the environment."""
    global _configured
    _configured = policy


def active_policy() -> UrlPolicy:
    """The configured policy, else the one the environment names (safe defaults when unset)."""
    return _configured if _configured is not None else UrlPolicy.from_env()


def open_serial(url: str, policy: UrlPolicy | None = None, **kwargs: Any) -> Any:
    """``serial.serial_for_url(url, **kwargs)`` for an allowed URL.

    Raises
    ------
    DeviceUrlRefused
        The policy refuses ``url``.
    LinkLost
        The port could not be opened (the reason is logged, not returned: it would tell which
        paths exist).
    """
    import serial

    (policy or active_policy()).check(url)
    try:
        return serial.serial_for_url(url, **kwargs)
    except (serial.SerialException, OSError, ValueError) as exc:
        log.info("cannot open %s: %s", url, exc)
        raise LinkLost(f"cannot open {url}: missing, busy, not permitted or not answering") from exc
