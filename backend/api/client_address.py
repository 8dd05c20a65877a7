"""The address of the client behind a request, for the per-address log-in limit.

``X-Forwarded-For`` is anyone's to write, so it is believed only when the connection
comes from a configured reverse proxy (``PHOTOCOLLAGE_TRUSTED_PROXIES``). Each proxy
appends the address it was connected from, so the header is read from the right:
trusted proxies are skipped and the first other address is the client. Whatever a
client put on the left of the header is never reached.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Iterable, Sequence

from fastapi import Request

from backend.settings import Network

UNKNOWN = "unknown"


def _ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(text.strip())
    except ValueError:
        return None


def _trusted(text: str, proxies: Sequence[Network]) -> bool:
    address = _ip(text)
    return address is not None and any(address in network for network in proxies)


def client_address(peer: str | None, forwarded_for: Iterable[str],
                   proxies: Sequence[Network]) -> str:
    """The client's address: ``peer`` (the connection's) unless ``peer`` is a trusted
    proxy, then the right-most address of ``forwarded_for`` (the header's values, in
    order) that is not a trusted proxy.

    A header that a trusted proxy passed on with an unparsable entry where the client
    should be gives the proxy's own address (one shared limit, not one per made-up name).
    """
    if not peer:
        return UNKNOWN
    if not _trusted(peer, proxies):
        return peer
    hops = [hop.strip() for value in forwarded_for for hop in value.split(",") if hop.strip()]
    for hop in reversed(hops):
        if _trusted(hop, proxies):
            continue
        address = _ip(hop)
        return str(address) if address is not None else peer
    return hops[0] if hops else peer  # every hop is one of ours


def of_request(request: Request, proxies: Sequence[Network]) -> str:
    """:func:`client_address` of a Starlette request."""
    peer = request.client.host if request.client else None
    return client_address(peer, request.headers.getlist("x-forwarded-for"), proxies)
