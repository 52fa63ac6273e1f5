"""Durable storage of the service: runs, specs, events, telemetry and uploaded plants."""

from quadftc.store.sqlite import Store

__all__ = ["Store"]
