"""Rig addresses: ``udp://HOST:PORT``, restricted to loopback unless explicitly allowed."""

from __future__ import annotations

import ipaddress
from urllib.parse import urlsplit


def check_loopback(host: str, allow_remote: bool = False) -> str:
    """``host`` if it is a loopback IPv4 address (or ``allow_remote``); else ``ValueError``."""
    try:
        addr = ipaddress.IPv4Address(host)
    except ValueError:
        raise ValueError(f"rig host must be a numeric IPv4 address such as 127.0.0.1, got {host!r}") from None
    if not addr.is_loopback and not allow_remote:
        raise ValueError(
            f"rig host {host} is not a loopback address: use 127.0.0.1 (a remote rig needs allow_remote, "
            "see docs/runtime.md)"
        )
    return host


def parse_udp_url(url: str, allow_remote: bool = False) -> tuple[str, int]:
    """``udp://127.0.0.1:P`` -> ``("127.0.0.1", P)``; ``ValueError`` naming the fix otherwise."""
    parts = urlsplit(url)
    if parts.scheme != "udp" or not parts.hostname or parts.path not in ("", "/"):
        raise ValueError(f"rig must look like udp://127.0.0.1:PORT, got {url!r}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if port is None or not 0 < port < 65536:
        raise ValueError(f"rig {url!r} needs a port between 1 and 65535, e.g. udp://127.0.0.1:5005")
    return check_loopback(parts.hostname, allow_remote), port
