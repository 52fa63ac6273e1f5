"""Zenoh key expressions of quadftc, written in one place.

Every run has its own namespace under a versioned prefix, so two runs (or two schema versions)
never see each other's samples:

    quadftc/@v1/<run_id>/plant/state   plant -> all        binary, every step          (codec.STATE)
    quadftc/@v1/<run_id>/ctrl/outer    outer -> inner      binary, every N-th step     (codec.OUTER)
    quadftc/@v1/<run_id>/ctrl/cmd      inner -> plant      binary, every step          (codec.COMMAND)
    quadftc/@v1/<run_id>/est           controller -> all   binary, when estimates move (codec.ESTIMATES)
    quadftc/@v1/<run_id>/fault         anyone -> plant     JSON fault command
    quadftc/@v1/<run_id>/events        anyone -> all       JSON events (watchdog, fault applied, ...)
    quadftc/@v1/<run_id>/status        plant -> all        JSON status with timing statistics

    quadftc/@v1/plants/<name>          liveliness token of an available plant node
    quadftc/@v1/plants/<name>/start    queryable: a JSON run request starts a run on that plant

`@v1` is a verbatim chunk (it starts with `@`), so no wildcard such as `quadftc/*/...` can match
it by accident; a later incompatible layout moves to `@v2`.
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


def plant_name_of(token_key: str) -> str:
    """The plant name of a liveliness token key (inverse of plant_token)."""
    head = PLANTS + "/"
    if not token_key.startswith(head) or "/" in token_key[len(head) :]:
        raise ValueError(f"not a plant token key: {token_key!r}")
    return token_key[len(head) :]
