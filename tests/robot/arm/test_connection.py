"""The connection's boundary without a robot: which --host is an address libfranka can use
(IPv4 only), and franky's exceptions turned into one line saying what to check."""

import pytest

from kgrl.errors import RobotError
from robot.arm.connection import check_host, explain, franky_exceptions, resolve, talking_to


@pytest.mark.parametrize(
    "host,mapped",
    [("::1", ""), ("[::1]", ""), ("fe80::1%eth0", ""), ("2001:db8::2", ""), ("::ffff:172.16.0.2", " (172.16.0.2)")],
)
def test_an_ipv6_host_is_refused_by_name(host, mapped):
    """libfranka receives the robot's state on a UDP socket bound to 0.0.0.0 (IPv4), so an
    IPv6 address could never work; it is refused before anything connects."""
    with pytest.raises(RobotError) as e:
        check_host(host)
    msg = str(e.value)
    assert msg.startswith(f"--host {host}: an IPv6 address; libfranka reaches the robot over IPv4 only")
    assert msg.endswith(f"give its IPv4 address{mapped} (franky-sim: 127.0.0.1)") and "\n" not in msg


@pytest.mark.parametrize(
    "host,match",
    [
        ("", "--host '': give the robot's FCI address"),
        ("172.16.0.2:1337", "give the address alone; libfranka always uses the FCI port 1337"),
        ("rob ot", "not a host name or IPv4 address"),
        ("robot;rm", "not a host name or IPv4 address"),
    ],
)
def test_a_host_that_is_not_an_address_is_refused(host, match):
    with pytest.raises(RobotError, match=match):
        check_host(host)


def test_a_host_resolves_to_its_ipv4_address():
    assert resolve("172.16.0.2") == "172.16.0.2" and resolve("127.0.0.7") == "127.0.0.7"
    assert resolve("localhost").startswith("127.")  # never ::1, even where it resolves first
    check_host("robot-1.lab.example")  # a name passes the check; resolving it is the probe's


def _instances():
    """One instance of every franky exception type (franky-control installed)."""
    pytest.importorskip("franky", reason="franky-control not installed (pip install 'kgrl[franka]')")
    out = []
    for cls in franky_exceptions():
        try:
            out.append(cls("libfranka: UDP receive: Timeout"))
        except TypeError:  # FrankaAPIError: an HTTP error of Desk, built from its reply
            out.append(cls("/api/system/token", 403, "Forbidden", {}, "no token"))
    return out


def test_every_franky_exception_type_becomes_one_line_naming_the_host():
    excs = _instances()
    names = {type(e).__name__ for e in excs}
    assert {"NetworkException", "ControlException", "IncompatibleVersionException", "DeskError"} <= names
    assert "TorqueSignalTimeoutException" in names  # beside franky.Exception, not below it
    for exc in excs:
        with pytest.raises(RobotError) as e, talking_to("172.16.0.2", "reading the robot's joints"):
            raise exc
        msg = str(e.value)
        assert msg.startswith("robot 172.16.0.2: reading the robot's joints failed: ") and "\n" not in msg, msg
        assert f"({type(exc).__name__});" in msg


def test_what_to_check_follows_what_failed():
    franky = pytest.importorskip("franky", reason="franky-control not installed (pip install 'kgrl[franka]')")

    udp = explain("172.16.0.2", franky.NetworkException("libfranka: UDP receive: Timeout"), "libfranka's connection")
    assert "UDP receive: Timeout" in udp and "is FCI active in Desk" in udp and "firewall let UDP" in udp
    tcp = explain("h", franky.NetworkException("libfranka: Connection timeout."), "libfranka's connection")
    assert "firewall" not in tcp and "FCI active in Desk" in tcp
    version = explain("h", franky.IncompatibleVersionException("server 9, library 10"), "libfranka's connection")
    assert "does not match the robot's system version" in version
    rt = explain("h", franky.RealtimeException("libfranka: unable to set realtime scheduling"), "connecting")
    assert "PREEMPT_RT" in rt


def test_other_errors_pass_through_talking_to():
    with pytest.raises(ZeroDivisionError), talking_to("h", "x"):
        1 / 0  # noqa: B018  (not franky's: a bug stays a bug, with its traceback)
