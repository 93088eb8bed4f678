"""The device-URL allow-list (issue 14 item 1): what a lab needs passes, everything else is refused
before pyserial sees it, at every open, with text that does not depend on what exists."""

from __future__ import annotations

import pytest

from device_bridge.errors import LinkLost
from device_bridge.telemetry import CsvStreamRecorder
from device_bridge.transport import SerialTransport
from device_bridge.url_policy import DeviceUrlRefused, UrlPolicy

ALLOWED = ["/dev/ttyACM0", "/dev/ttyUSB12", "/dev/ttyS0", "/dev/serial/by-id/usb-Teensyduino_USB_Serial_123-if00",
           "/dev/pts/5", "COM3", "socket://127.0.0.1:5760", "socket://localhost:1", "socket://[::1]:5760",
           "rfc2217://127.0.0.1:2217"]
REFUSED = [
    "spy:///x?file=/tmp/victim", "spy://socket://127.0.0.1:5760?file=/tmp/x", "hwgrep://.*", "alt:///dev/ttyS0?class=PosixPollSerial",
    "/etc/passwd", "/tmp/refbike.db", "/dev/../etc/passwd", "/dev/tty/../../etc/passwd", "/dev/serial/by-id/..",
    "/dev/sda", "relative/path", "socket://10.0.0.1:5760", "socket://evil.example:80", "socket://127.0.0.1@evil:80",
    "socket://evil@127.0.0.1:80", "socket://127.0.0.1:80/path", "socket://127.0.0.1:80#x", "socket://127.0.0.1:0",
    "socket://127.0.0.1:70000", "socket://127.0.0.1", "SOCKET://127.0.0.1:5760", "Socket://127.0.0.1:5760",
    "LOOP://", "loop://", "socket://127.0.0.1:5760?logging=debug", "rfc2217://127.0.0.1:2217?logging=debug",
    " /dev/ttyACM0", "/dev/ttyACM0 ", "/dev/ttyACM0\n", "socket://127.0.0.1:57\t60", "/dev/tty\x00ACM0",
    "socket://１２７.0.0.1:80", "cp2110://0001:0004:00", "file:///etc/passwd", "", "127.0.0.1:5760", "socket:127.0.0.1:5760",
    "COM0", "COM1:", "\\\\.\\COM3",
]


@pytest.mark.parametrize("url", ALLOWED)
def test_lab_urls_pass(url: str) -> None:
    assert UrlPolicy().check(url) == url


@pytest.mark.parametrize("url", REFUSED)
def test_everything_else_is_refused(url: str) -> None:
    with pytest.raises(DeviceUrlRefused):
        UrlPolicy().check(url)


def test_loop_only_when_allowed_and_hosts_configurable() -> None:
    assert UrlPolicy(allow_loop=True).check("loop://") == "loop://"
    with pytest.raises(DeviceUrlRefused):
        UrlPolicy(allow_loop=True).check("loop://?logging=debug")
    assert UrlPolicy(hosts=("Bench-Pi.lab",)).check("socket://bench-pi.lab:5760")
    with pytest.raises(DeviceUrlRefused):
        UrlPolicy(hosts=("bench-pi.lab",)).check("socket://127.0.0.1:5760")


def test_no_scheme_gets_a_clear_error() -> None:
    with pytest.raises(DeviceUrlRefused, match="no scheme: write socket://127.0.0.1:5760"):
        UrlPolicy().check("127.0.0.1:5760")


def test_refusal_text_does_not_depend_on_existence(tmp_path) -> None:
    real = tmp_path / "exists"
    real.write_text("x")
    msgs = []
    for path in (str(real), str(tmp_path / "missing")):
        with pytest.raises(DeviceUrlRefused) as info:
            UrlPolicy().check(path)
        msgs.append(str(info.value).replace(path, "P"))
    assert msgs[0] == msgs[1]
    # an allowed path that cannot be opened: no operating-system reason (missing? forbidden?) in the text
    with pytest.raises(LinkLost) as info:
        SerialTransport("/dev/ttyREFBIKENOPE0", baudrate=None, reconnect_attempts=0).open()
    assert str(info.value) == "cannot open /dev/ttyREFBIKENOPE0: missing, busy, not permitted or not answering"


def test_spy_url_never_writes_at_open(tmp_path, monkeypatch) -> None:
    victim = tmp_path / "victim.db"
    victim.write_bytes(b"precious")
    monkeypatch.delenv("REFBIKE_DEVICE_ALLOW_LOOP", raising=False)
    for url in (f"spy://loop://?file={victim}", "loop://?logging=debug", f"{victim}"):
        with pytest.raises(DeviceUrlRefused):
            SerialTransport(url, baudrate=None).open()
        recorder = CsvStreamRecorder(url)
        with pytest.raises(DeviceUrlRefused):
            recorder.start(tmp_path / "out.log")
    assert victim.read_bytes() == b"precious"


def test_environment_names_the_policy(monkeypatch) -> None:
    monkeypatch.setenv("REFBIKE_DEVICE_HOSTS", '["10.1.2.3"]')
    monkeypatch.setenv("REFBIKE_DEVICE_ALLOW_LOOP", "true")
    policy = UrlPolicy.from_env()
    assert policy.check("socket://10.1.2.3:1") and policy.check("loop://")
    with pytest.raises(DeviceUrlRefused):
        policy.check("socket://127.0.0.1:1")
