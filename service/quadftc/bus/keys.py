"""Zenoh key expressions of quadftc, written in one place: every run has its own namespace under
the versioned prefix quadftc/@v1/<run_id>/..., plant nodes live under quadftc/@v1/plants/<name>.
The table of keys, who publishes on each and when: docs/wire.md.
"""

from __future__ import annotations

PREFIX = "quadftc/@v1"
PLANTS = f"{PREFIX}/plants"
ALL_PLANTS = f"{PLANTS}/*"  # liveliness subscription: every plant node

_FORBIDDEN = set("/*$#?@ ")


def check_chunk(name: str, what: str = "name") -> str:
    """A run id or plant name must be one plain key-expression chunk (no '/', wildcards, '$', '#',
    '?', '@', spaces); raises ValueError otherwise."""
    if not isinstance(name, str) or not name or _FORBIDDEN.intersection(name):
        raise ValueError(f"{what} must be a non-empty key-expression chunk without / * $ # ? @ or spaces, got {name!r}")
    return name


def run_prefix(run_id: str) -> str:
    return f"{PREFIX}/{check_chunk(run_id, 'run_id')}"


def run_all(run_id: str) -> str:
    """Everything of one run (for a recorder)."""
    return f"{run_prefix(run_id)}/**"


def state(run_id: str) -> str:
    return f"{run_prefix(run_id)}/plant/state"


def outer(run_id: str) -> str:
    return f"{run_prefix(run_id)}/ctrl/outer"


def cmd(run_id: str) -> str:
    return f"{run_prefix(run_id)}/ctrl/cmd"


def est(run_id: str) -> str:
    return f"{run_prefix(run_id)}/est"


def fault(run_id: str) -> str:
    return f"{run_prefix(run_id)}/fault"


def events(run_id: str) -> str:
    return f"{run_prefix(run_id)}/events"


def status(run_id: str) -> str:
    return f"{run_prefix(run_id)}/status"


def plant_token(name: str) -> str:
    """Liveliness token a plant node holds while it is available."""
    return f"{PLANTS}/{check_chunk(name, 'plant name')}"


def plant_start(name: str) -> str:
    """Queryable of a plant node that accepts run requests."""
    return f"{plant_token(name)}/start"


def plant_info(name: str) -> str:
    """Queryable of a plant node that tells what its plant is (quadftc.bus.messages.PlantInfo)."""
    return f"{plant_token(name)}/info"


def plant_name_of(token_key: str) -> str:
    """The plant name of a liveliness token key (inverse of plant_token)."""
    head = PLANTS + "/"
    if not token_key.startswith(head) or "/" in token_key[len(head) :]:
        raise ValueError(f"not a plant token key: {token_key!r}")
    return token_key[len(head) :]
