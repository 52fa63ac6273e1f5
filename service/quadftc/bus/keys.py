"""Zenoh key expressions of quadftc, written in one place: every run has its own namespace under
the versioned prefix quadftc/@v1/<run_id>/..., plant nodes live under quadftc/@v1/plants/<name>.
A run flown on a remote plant node has the plant's name in its id, `<plant>@<id>` (plant_run_id),
so an access-control rule fixed before any run exists (`quadftc/@v1/<plant>@$*/...`) can confine
that plant's user to the runs it flies ('@' is never in a plant name, so no name is a prefix of
another's runs). The table of keys, who publishes on each and when: docs/wire.md.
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


OWNER_SEPARATOR = "@"  # between the plant's name and the run's own id in a remote run's id


def check_run_id(run_id: str) -> str:
    """A run id is one chunk (check_chunk), or `<plant name>@<chunk>` for a remote plant's run;
    raises ValueError otherwise."""
    if isinstance(run_id, str) and OWNER_SEPARATOR in run_id:
        plant, _, own = run_id.partition(OWNER_SEPARATOR)
        check_chunk(plant, "the plant name of a run_id")
        check_chunk(own, "run_id")
        return run_id
    return check_chunk(run_id, "run_id")


def plant_run_id(plant: str, own_id: str) -> str:
    """The id of a run on plant node `plant`: its keys match plant_runs(plant)."""
    return check_run_id(f"{check_chunk(plant, 'plant name')}{OWNER_SEPARATOR}{own_id}")


def plant_runs(plant: str) -> str:
    """The key chunk that matches every run id of plant `plant` (for access control)."""
    return f"{check_chunk(plant, 'plant name')}{OWNER_SEPARATOR}$*"


def run_prefix(run_id: str) -> str:
    return f"{PREFIX}/{check_run_id(run_id)}"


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
