"""Domain errors of the service, mapped to HTTP statuses in one place (quadftc.api.app)."""

from __future__ import annotations


class NotFound(LookupError):
    """An unknown run, plant or scenario named in the path (404)."""


class Conflict(RuntimeError):
    """The request does not fit the resource's state (409)."""


class Invalid(ValueError):
    """A well-formed request that cannot be applied, e.g. a fault in the past (422)."""


class NoRoom(RuntimeError):
    """A storage limit is reached and nothing may be pruned to make room (507)."""
