"""drivers/urls.py: the one link-URL parser (robot links, CommBox link, command-line checks)."""

from __future__ import annotations

import pytest

from drivers.urls import parse_link_url


@pytest.mark.parametrize(
    ("text", "scheme", "host", "port", "path", "baud"),
    [
        ("tcp://127.0.0.1:8101", "tcp", "127.0.0.1", 8101, "", None),
        ("TCP://localhost:25001", "tcp", "localhost", 25001, "", None),
        ("serial:///dev/ttyUSB0?baud=9600", "serial", "", None, "/dev/ttyUSB0", 9600),
        ("serial:///dev/ttyS1", "serial", "", None, "/dev/ttyS1", None),
        ("/dev/pts/7", "serial", "", None, "/dev/pts/7", None),
        ("  /dev/pts/7 ", "serial", "", None, "/dev/pts/7", None),
        ("loop://", "loop", "", None, "", None),
        ("sim://", "sim", "", None, "", None),
    ],
)
def test_accepted_forms(text, scheme, host, port, path, baud):
    url = parse_link_url(text)
    assert (url.scheme, url.host, url.port, url.path, url.baud) == (scheme, host, port, path, baud)
    assert not url.mavlink


def test_pyserial_url_keeps_its_options_but_gives_up_baud():
    url = parse_link_url("socket://127.0.0.1:25011?baud=115200&logging=debug")
    assert url.is_serial and url.baud == 115200
    assert url.serial_target() == "socket://127.0.0.1:25011?logging=debug"


def test_sim_options_are_left_to_the_simulator():
    assert parse_link_url("sim://?aircraft=3&loss=0.1").query == {"aircraft": "3", "loss": "0.1"}


def test_mavlink_forms():
    udp = parse_link_url("mavlink+udp://127.0.0.1:14550")
    assert (udp.mavlink, udp.scheme, udp.port) == (True, "udp", 14550)
    ser = parse_link_url("mavlink+serial:///dev/ttyACM0?baud=57600")
    assert (ser.mavlink, ser.path, ser.baud) == (True, "/dev/ttyACM0", 57600)
    raw = parse_link_url("mavlink:udpin:127.0.0.1:14550")
    assert (raw.mavlink, raw.path) == (True, "udpin:127.0.0.1:14550")


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("serial:/dev/ttyUSB0", "did you mean serial:///dev/ttyUSB0?"),
        ("serial://dev/ttyUSB0", "did you mean serial:///dev/ttyUSB0?"),
        ("ttyUSB0", "did you mean serial:///dev/ttyUSB0?"),
        ("dev/ttyS0", "did you mean serial:///dev/ttyS0?"),
        ("tcp://127.0.0.1", "expected tcp://HOST:PORT"),
        ("tcp://127.0.0.1:0", "1-65535"),
        ("tcp://127.0.0.1:70000", "1-65535"),
        ("tcp://127.0.0.1:port", "1-65535"),
        ("tcp://127.0.0.1:8101?timeout=3", "takes no options"),
        ("serial:///dev/ttyS0?baud=fast", "baud must be a whole number"),
        ("serial:///dev/ttyS0?baud=0", "baud must be a whole number"),
        ("serial:///dev/ttyS0?speed=9600", "takes only ?baud=N"),
        ("serial:///dev/ttyS0?baud=9600&baud=19200", "given twice"),
        ("http://127.0.0.1:80", "unknown link scheme 'http:'"),
        ("1=tcp://127.0.0.1:8101", "not a link URL"),
        ("", "empty link URL"),
        ("mavlink://x", "expected mavlink:CONNECTION"),
    ],
)
def test_refused_forms_get_one_line_naming_the_url(text, says):
    with pytest.raises(ValueError) as info:
        parse_link_url(text)
    message = str(info.value)
    assert says in message and "\n" not in message
    if text:
        assert repr(text.strip()) in message or text in message


@pytest.mark.parametrize("text", ["sim://", "mavlink+tcp://127.0.0.1:5760", "mavlink:udpin:x:1"])
def test_robot_links_refuse_what_cannot_carry_arcos(text):
    from drivers.urls import parse_robot_link_url

    with pytest.raises(ValueError, match="a robot link is tcp://HOST:PORT"):
        parse_robot_link_url(text)


def test_robot_links_accept_tcp_and_serial_forms():
    from drivers.urls import parse_robot_link_url

    for text in (
        "tcp://127.0.0.1:8101",
        "/dev/ttyS0",
        "serial:///dev/ttyUSB0?baud=9600",
        "loop://",
    ):
        assert parse_robot_link_url(text).text == text
