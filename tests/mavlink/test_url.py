"""`--port mavlink:...` as pymavlink spells its devices, and one-line errors for anything else."""

import pytest

from firmware_bridge.mavlink.url import MavlinkEndpoint, parse_mavlink_url


@pytest.mark.parametrize(
    ("url", "endpoint"),
    [
        ("mavlink:tcp:127.0.0.1:5760", MavlinkEndpoint("tcp", "127.0.0.1:5760", 57600)),
        ("mavlink:udpin:0.0.0.0:14550", MavlinkEndpoint("udpin", "0.0.0.0:14550", 57600)),
        ("mavlink:udpout:192.168.1.5:14550", MavlinkEndpoint("udpout", "192.168.1.5:14550", 57600)),
        ("mavlink:/dev/ttyTHS1?baud=921600", MavlinkEndpoint("serial", "/dev/ttyTHS1", 921600)),
        ("mavlink:/dev/ttyACM0", MavlinkEndpoint("serial", "/dev/ttyACM0", 57600)),
    ],
)
def test_the_urls_a_user_writes(url, endpoint):
    assert parse_mavlink_url(url) == endpoint


@pytest.mark.parametrize(
    ("url", "says"),
    [
        ("mavlink:tcp:127.0.0.1", "not a MAVLink port"),
        ("mavlink:tcp::5760", "not a MAVLink port"),
        ("mavlink:tcp:host:99999", "not a MAVLink port"),
        ("mavlink:serial:/dev/ttyS0", "not a MAVLink port"),
        ("mavlink:/dev/ttyTHS1?baud=fast", "baud must be a positive integer, not 'fast'"),
        ("mavlink:/dev/ttyTHS1?speed=9600", "the only option of a serial MAVLink port is baud=N"),
    ],
)
def test_a_malformed_url_is_refused_in_one_line(url, says):
    with pytest.raises(ValueError, match=says) as error:
        parse_mavlink_url(url)
    assert "\n" not in str(error.value) and str(error.value).startswith(f"--port {url}")
