"""Which addresses a server may listen on: loopback only, unless the user says otherwise."""

from __future__ import annotations

import ipaddress


def is_loopback(host: str) -> bool:
    """Whether a server listening on ``host`` is reachable from this machine only.

    ``host`` is an address (IPv4, IPv6, or IPv4 mapped into IPv6 as ``::ffff:127.0.0.1``, which
    is how a dual-stack socket bound to 127.0.0.1 reports itself) or ``localhost``; any other host
    name may resolve to any interface and is not loopback.
    """
    if host == "localhost":
        return True
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return address.ipv4_mapped.is_loopback
    return address.is_loopback
