"""The campaign file: a base scenario, a plant, and the dimensions to vary.

A campaign (TOML or JSON, the same keys) names its base scenario (`scenario`, a preset, or
`spec`, a full scenario table), its plant, and what to lay over the base for every flight:
`[[fault]]` tables (added to the base's faults), `[controller]`, `[initial]`, `[reference]`
and `duration_s`. Any value there is one of

- a plain value: the same for every flight (a vector field, such as `initial.p`, takes a list);
- a list (on a field that takes one value), or `{grid = [...]}`: a grid dimension;
- `{random = [lo, hi]}`: a seeded uniform draw (integers when both ends are integers; vectors
  when the ends are vectors), `{choice = [...]}`: a seeded draw from the list.

The flights are the product of the grid dimensions, `samples` times each (the random ones drawn
anew for each sample, from `seed`). A fault table's `kind` may vary too: each flight keeps the
table's fields that its kind has.
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from quadftc.sim.presets import preset
from quadftc.sim.scenario import ControllerOverrides, FaultSpec, InitialSpec, ReferenceSpec, ScenarioSpec

MAX_FLIGHTS = 100_000  # a typo in a grid must not queue a million flights
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
BUILT_IN_PLANT = "quadrotor"


class PlantFile(BaseModel):
    """An FMU of one's own (paths relative to the campaign file), with its variable mapping."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    fmu: str
    mapping: str | None = None


class Campaign(BaseModel):
    """The campaign file as read (dimensions not yet expanded: see `flights`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(pattern=NAME_PATTERN)
    description: str = ""
    scenario: str | None = Field(default=None, description="a preset (quadftc run --list)")
    spec: dict[str, Any] | None = Field(default=None, description="a full scenario instead of a preset")
    plant: str | PlantFile = Field(default=BUILT_IN_PLANT, description="'quadrotor' (built-in), or {fmu, mapping}")
    transport: Literal["inproc", "zenoh"] = "inproc"
    seed: int = 0
    samples: int = Field(default=1, ge=1, le=MAX_FLIGHTS)
    fault: list[dict[str, Any]] = Field(default_factory=list)
    controller: dict[str, Any] = Field(default_factory=dict)
    initial: dict[str, Any] = Field(default_factory=dict)
    reference: dict[str, Any] = Field(default_factory=dict)
    duration_s: Any = None
    maps: list[tuple[str, str]] = Field(default_factory=list, description="dimension pairs of the tolerance maps")

    @model_validator(mode="after")
    def _one_base(self) -> Campaign:
        if (self.scenario is None) == (self.spec is None):
            raise ValueError("give the base scenario as either `scenario` (a preset) or `spec` (a table), not both")
        return self

    def base(self) -> ScenarioSpec:
        if self.spec is not None:
            return ScenarioSpec.model_validate(self.spec)
        try:
            return preset(str(self.scenario))
        except KeyError as exc:
            raise ValueError(str(exc.args[0])) from None


def load(path: str | Path) -> Campaign:
    """Read a campaign file (.toml, else JSON); a ValueError says what is wrong with it."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        kind = "TOML" if path.suffix.lower() == ".toml" else "JSON"
        raise ValueError(f"not valid {kind}: {exc}") from None
    return parse(data)


def parse(data: object) -> Campaign:
    try:
        return Campaign.model_validate(data)
    except ValidationError as exc:
        raise ValueError(_short(exc)) from None


def _short(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:5]:
        where = ".".join(str(x) for x in err["loc"]) or "campaign"
        parts.append(f"{where}: {err['msg']}")
    return "; ".join(parts)


# --------------------------------------------------------------------------------------------
# Dimensions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Dim:
    """One varied value: `name` (its column stem, e.g. fault.rotor), where it goes (`section`,
    the fault table's index, `field`), and how it varies."""

    name: str
    section: str  # fault, controller, initial, reference, top
    index: int  # the fault table (0 elsewhere)
    field: str
    how: Literal["grid", "random", "choice"]
    values: tuple[Any, ...]  # the grid or the choices; (lo, hi) for random


_SECTIONS: dict[str, type[BaseModel]] = {
    "controller": ControllerOverrides,
    "initial": InitialSpec,
    "reference": ReferenceSpec,
}


def _takes_list(section: str, field: str) -> bool:
    """Whether a field's own value is a list (a vector, the waypoints): a plain list there is
    that value, not a grid."""
    if section == "fault":
        return field in ("sigma_tau", "sigma_tau0", "peak_n")
    model = _SECTIONS.get(section)
    return model is not None and field in model.model_fields and isinstance(_default(model, field), list)


def _default(model: type[BaseModel], field: str) -> object:
    info = model.model_fields[field]
    return info.default_factory() if info.default_factory is not None else info.default  # type: ignore[call-arg]


def _dim(name: str, section: str, index: int, field: str, value: object) -> Dim | None:
    """The dimension a value makes (None: a plain value)."""
    if isinstance(value, dict) and len(value) == 1 and next(iter(value)) in ("grid", "random", "choice"):
        how, values = next(iter(value.items()))
        if not isinstance(values, list) or not values:
            raise ValueError(f"{name}: {how} needs a non-empty list")
        if how == "random" and len(values) != 2:
            raise ValueError(f"{name}: random needs [lo, hi]")
        return Dim(name, section, index, field, how, tuple(values))
    if isinstance(value, list) and not _takes_list(section, field):
        if not value:
            raise ValueError(f"{name}: an empty grid")
        return Dim(name, section, index, field, "grid", tuple(value))
    return None


def dimensions(c: Campaign) -> tuple[list[Dim], dict[tuple[str, int], dict[str, Any]]]:
    """The varied values in file order, and the plain ones by (section, fault index)."""
    dims: list[Dim] = []
    fixed: dict[tuple[str, int], dict[str, Any]] = {}
    tables = [("fault", i, t) for i, t in enumerate(c.fault)]
    tables += [(s, 0, getattr(c, s)) for s in ("controller", "initial", "reference")]
    tables.append(("top", 0, {} if c.duration_s is None else {"duration_s": c.duration_s}))
    for section, index, table in tables:
        plain = fixed.setdefault((section, index), {})
        for field, value in table.items():
            dim = _dim(_stem(c, section, index, field), section, index, field, value)
            if dim is None:
                plain[field] = value
            else:
                dims.append(dim)
    return dims, fixed


def _stem(c: Campaign, section: str, index: int, field: str) -> str:
    if section == "top":
        return field
    if section == "fault":
        return f"fault.{field}" if len(c.fault) == 1 else f"fault{index + 1}.{field}"
    return f"{section}.{field}"


# --------------------------------------------------------------------------------------------
# Flights
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Flight:
    index: int
    values: dict[str, Any]  # dimension name -> the value this flight flies
    spec: ScenarioSpec


def count(c: Campaign) -> int:
    dims, _ = dimensions(c)
    return math.prod(len(d.values) for d in dims if d.how == "grid") * c.samples


def flights(c: Campaign, limit: int = MAX_FLIGHTS) -> list[Flight]:
    """Every flight of the campaign, validated (a ValueError names the first flight that cannot
    be flown, by its values)."""
    dims, fixed = dimensions(c)
    n = count(c)
    if n > limit:
        raise ValueError(f"the campaign has {n} flights; at most {limit} are allowed")
    base = c.base()
    grid = [d for d in dims if d.how == "grid"]
    drawn = [d for d in dims if d.how != "grid"]
    rng = np.random.default_rng(c.seed)
    out: list[Flight] = []
    for point in itertools.product(*(d.values for d in grid)):
        for _ in range(c.samples):
            values = {d.name: v for d, v in zip(grid, point)}
            values.update({d.name: _draw(rng, d) for d in drawn})
            out.append(Flight(len(out), values, _flight_spec(c, base, dims, fixed, values, len(out))))
    return out


def _draw(rng: np.random.Generator, d: Dim) -> Any:
    if d.how == "choice":
        return d.values[int(rng.integers(len(d.values)))]
    lo, hi = d.values
    if isinstance(lo, list) or isinstance(hi, list):
        lo_v, hi_v = np.broadcast_arrays(np.asarray(lo, float), np.asarray(hi, float))
        return [float(x) for x in rng.uniform(lo_v, hi_v)]
    if isinstance(lo, int) and isinstance(hi, int) and not isinstance(lo, bool):
        return int(rng.integers(lo, hi + 1))
    return float(rng.uniform(float(lo), float(hi)))


def _flight_spec(
    c: Campaign,
    base: ScenarioSpec,
    dims: list[Dim],
    fixed: dict[tuple[str, int], dict[str, Any]],
    values: dict[str, Any],
    index: int,
) -> ScenarioSpec:
    tables = {key: dict(plain) for key, plain in fixed.items()}
    for d in dims:
        tables[(d.section, d.index)][d.field] = values[d.name]
    start = tables[("initial", 0)]
    try:
        faults = [_fault(tables[("fault", i)]) for i in range(len(c.fault))]
        return base.with_overrides(
            name=f"{c.name}-{index:05d}",
            faults=list(base.faults) + faults,
            controller=tables[("controller", 0)],
            # a base without a start starts on its reference, unless the campaign sets one
            initial={**base.initial.model_dump(), **start} if base.initial is not None else (start or None),
            reference={**base.reference.model_dump(), **tables[("reference", 0)]},
            duration_s=tables[("top", 0)].get("duration_s"),
        )
    except ValueError as exc:
        msg = _short(exc) if isinstance(exc, ValidationError) else str(exc)
        raise ValueError(f"flight {index} ({_describe(values)}): {msg}") from None


def _fault(table: dict[str, Any]) -> dict[str, Any]:
    """A fault table's fields for its kind (a varied kind keeps the fields it has)."""
    from pydantic import TypeAdapter

    kind = table.get("kind")
    models = {m.model_fields["kind"].default: m for m in _fault_models()}
    if kind not in models:
        raise ValueError(f"unknown fault kind {kind!r}; known: {', '.join(models)}")
    unknown = sorted(set(table) - {f for m in models.values() for f in m.model_fields})
    if unknown:
        raise ValueError(f"unknown fault field(s) {', '.join(unknown)}")
    fields = models[kind].model_fields
    data = {k: v for k, v in table.items() if k in fields}
    TypeAdapter(FaultSpec).validate_python(data)
    return data


def _fault_models() -> list[type[BaseModel]]:
    """The fault models of the FaultSpec union (one list of kinds: the scenario's)."""
    union = get_args(FaultSpec)[0]
    return list(get_args(union))


def _describe(values: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v}" for k, v in values.items()) or "the base scenario"
