"""Which address a request comes from: X-Forwarded-For only from trusted proxies, read
from the right."""

from __future__ import annotations

import ipaddress

import pytest

from backend.api.client_address import UNKNOWN, client_address

PROXIES = (ipaddress.ip_network("10.0.0.0/8"), ipaddress.ip_network("::1/128"))


@pytest.mark.parametrize("forwarded", [[], ["203.0.113.7"], ["1.2.3.4, 203.0.113.7"],
                                       ["10.0.0.9"]])
def test_without_trusted_proxies_the_header_is_ignored(forwarded: list[str]) -> None:
    assert client_address("192.0.2.1", forwarded, ()) == "192.0.2.1"


def test_a_peer_that_is_not_one_of_the_proxies_is_the_client() -> None:
    assert client_address("192.0.2.1", ["203.0.113.7"], PROXIES) == "192.0.2.1"
    assert client_address("testclient", ["203.0.113.7"], PROXIES) == "testclient"


def test_behind_a_trusted_proxy_the_last_untrusted_hop_is_the_client() -> None:
    assert client_address("10.0.0.2", ["203.0.113.7"], PROXIES) == "203.0.113.7"
    # what the client wrote itself is on the left and never reached
    assert client_address("10.0.0.2", ["6.6.6.6, 203.0.113.7"], PROXIES) == "203.0.113.7"
    # a chain of our proxies is skipped; several header lines are one list
    assert client_address("10.0.0.2", ["6.6.6.6, 203.0.113.7", "10.1.1.1"],
                          PROXIES) == "203.0.113.7"
    assert client_address("::1", [" 2001:db8::5 "], PROXIES) == "2001:db8::5"


def test_odd_headers_from_a_trusted_proxy() -> None:
    assert client_address("10.0.0.2", [], PROXIES) == "10.0.0.2"
    assert client_address("10.0.0.2", [" , "], PROXIES) == "10.0.0.2"
    assert client_address("10.0.0.2", ["10.0.0.3, 10.0.0.4"], PROXIES) == "10.0.0.3"
    # garbage where the client should be: the proxy's own address, not a made-up key
    assert client_address("10.0.0.2", ["203.0.113.7, not-an-ip"], PROXIES) == "10.0.0.2"


def test_no_peer() -> None:
    assert client_address(None, ["203.0.113.7"], PROXIES) == UNKNOWN
