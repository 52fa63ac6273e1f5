"""`quadftc router [--listen EP ...]`: a Zenoh router for distributed set-ups.

A Python session in mode "router" (multicast scouting off, like every quadftc session); a stock
zenohd on the same endpoint does the same job. Participants connect to it in client or peer mode.
"""

from __future__ import annotations

from quadftc.bus.session import DEFAULT_ROUTER_ENDPOINT, BusConfig


def router_config(listen: tuple[str, ...] = (DEFAULT_ROUTER_ENDPOINT,), low_latency: bool = True) -> BusConfig:
    return BusConfig(mode="router", listen=tuple(listen) or (DEFAULT_ROUTER_ENDPOINT,), low_latency=low_latency)
