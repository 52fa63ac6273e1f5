"""Generate modelDescription.xml and the C headers variables.h and allocation.h.

variables.h and the XML come from one variable table (fmu_vars.py); allocation.h carries the
structure of M of eq. (2) from quadftc/params.py. Pure functions of their inputs -> text, so they
are cheap to test and the build can hash their output. The headers are generated at build time
(never committed) and shipped in the FMU's sources/, so the C code, the XML and the Python
tables cannot drift apart.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from quadftc.params import FLIGHT_S, INNER_PERIOD_S
from quadftc.plant.fmu_vars import UNIT_FACTORS, UNITS, FmuVar

_C_TYPE = {"Real": "TYPE_REAL", "Integer": "TYPE_INTEGER", "Boolean": "TYPE_BOOLEAN"}
_C_CAUSALITY = {
    "parameter": "CAUSALITY_PARAMETER",
    "calculatedParameter": "CAUSALITY_CALCULATED_PARAMETER",
    "input": "CAUSALITY_INPUT",
    "output": "CAUSALITY_OUTPUT",
}
_C_VARIABILITY = {
    "fixed": "VARIABILITY_FIXED",
    "tunable": "VARIABILITY_TUNABLE",
    "continuous": "VARIABILITY_CONTINUOUS",
    "discrete": "VARIABILITY_DISCRETE",
}


def _num(value: float | int | bool) -> str:
    """Shortest round-trip text of a start value (same digits in XML and C)."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _xml_start(v: FmuVar) -> str:
    # a calculatedParameter's value is the C table's (initial="calculated" forbids a start)
    if v.start is None or v.causality == "calculatedParameter":
        return ""
    if v.type == "Boolean":
        return f' start="{"true" if v.start else "false"}"'
    return f' start="{_num(v.start)}"'


def _xml_root(identifier: str, guid: str, description: str, generation_tool: str) -> list[str]:
    return [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(identifier)}",
        f"  guid={quoteattr(guid)}",
        f"  description={quoteattr(description)}",
        f"  generationTool={quoteattr(generation_tool)}",
        '  variableNamingConvention="flat"',
        '  numberOfEventIndicators="0">',
        "",
    ]


def _xml_co_simulation(identifier: str, source_files: list[str]) -> list[str]:
    return [
        f"  <CoSimulation modelIdentifier={quoteattr(identifier)}",
        '    canHandleVariableCommunicationStepSize="true"',
        '    canInterpolateInputs="false" maxOutputDerivativeOrder="0"',
        '    canGetAndSetFMUstate="false" canSerializeFMUstate="false"',
        '    providesDirectionalDerivative="false"',
        '    canBeInstantiatedOnlyOncePerProcess="false" needsExecutionTool="false">',
        "    <SourceFiles>",
        *[f"      <File name={quoteattr(name)}/>" for name in source_files],
        "    </SourceFiles>",
        "  </CoSimulation>",
        "",
    ]


def _xml_units(variables: tuple[FmuVar, ...]) -> list[str]:
    """The units the Real variables use, in SI base-unit exponents."""
    lines = ["  <UnitDefinitions>"]
    for unit in sorted({v.unit for v in variables if v.type == "Real"}):
        exps = "".join(f' {k}="{e}"' for k, e in UNITS[unit].items())
        factor = f' factor="{_num(UNIT_FACTORS[unit])}"' if unit in UNIT_FACTORS else ""
        lines.append(f"    <Unit name={quoteattr(unit)}><BaseUnit{exps}{factor}/></Unit>")
    return [*lines, "  </UnitDefinitions>", ""]


def _xml_logging_and_experiment(step_size: float, stop_time: float) -> list[str]:
    return [
        "  <LogCategories>",
        '    <Category name="logStatusError" description="errors (always logged)"/>',
        '    <Category name="logAll" description="all messages"/>',
        "  </LogCategories>",
        "",
        f'  <DefaultExperiment startTime="0" stopTime="{_num(stop_time)}" stepSize="{_num(step_size)}"/>',
        "",
    ]


def _xml_variables(variables: tuple[FmuVar, ...]) -> list[str]:
    lines = ["  <ModelVariables>"]
    for v in variables:
        initial = ' initial="exact"' if v.causality == "parameter" else ""
        unit = f" unit={quoteattr(v.unit)}" if v.type == "Real" else ""
        lines += [
            f"    <!-- index {v.vr + 1} -->",
            f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{v.vr}"'
            f' causality="{v.causality}" variability="{v.variability}"{initial}'
            f" description={quoteattr(v.description)}>",
            f"      <{v.type}{_xml_start(v)}{unit}/>",
            "    </ScalarVariable>",
        ]
    return [*lines, "  </ModelVariables>", ""]


def _dependencies(v: FmuVar, no_feedthrough: frozenset[str]) -> str:
    """' dependencies=""' for an output no input reaches at the same instant (a master may then
    order the exchange without an algebraic loop); else nothing: it may depend on every input."""
    return ' dependencies=""' if v.name in no_feedthrough else ""


def _xml_structure(variables: tuple[FmuVar, ...], no_feedthrough: frozenset[str] = frozenset()) -> list[str]:
    """Every output is an output and an initial unknown, and so is every calculatedParameter an
    initial unknown; the outputs in `no_feedthrough` depend on no input."""
    outputs = [v for v in variables if v.causality == "output"]
    initial = [v for v in variables if v.causality in ("output", "calculatedParameter")]
    return [
        "  <ModelStructure>",
        "    <Outputs>",
        *[f'      <Unknown index="{v.vr + 1}"{_dependencies(v, no_feedthrough)}/>' for v in outputs],
        "    </Outputs>",
        "    <InitialUnknowns>",
        *[f'      <Unknown index="{v.vr + 1}"/>' for v in initial],
        "    </InitialUnknowns>",
        "  </ModelStructure>",
        "",
    ]


def model_description_xml(
    identifier: str,
    variables: tuple[FmuVar, ...],
    guid: str,
    description: str,
    source_files: list[str],
    generation_tool: str = "quadftc",
    step_size: float = INNER_PERIOD_S,
    stop_time: float = FLIGHT_S,
    no_feedthrough: frozenset[str] = frozenset(),
) -> str:
    """FMI 2.0 Co-Simulation modelDescription.xml (index of a variable = vr + 1); the outputs in
    `no_feedthrough` are declared to depend on no input."""
    lines = [
        *_xml_root(identifier, guid, description, generation_tool),
        *_xml_co_simulation(identifier, source_files),
        *_xml_units(variables),
        *_xml_logging_and_experiment(step_size, stop_time),
        *_xml_variables(variables),
        *_xml_structure(variables, no_feedthrough),
        "</fmiModelDescription>",
        "",
    ]
    return "\n".join(lines)


# FMI 3.0: the same table, in the 3.0 names (Real -> Float64, Integer -> Int32)
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _xml3_variables(variables: tuple[FmuVar, ...]) -> list[str]:
    """The table's variables, then time: FMI 3.0 asks for the independent variable, which takes the
    value reference after the table's (the FMI 3.0 glue serves it as VR_TIME)."""
    lines = [
        "  <ModelVariables>",
        f'    <Float64 name="time" valueReference="{len(variables)}" causality="independent"'
        ' variability="continuous" description="simulation time [s]"/>',
    ]
    for v in variables:
        initial = ' initial="exact"' if v.causality == "parameter" else ""
        unit = f" unit={quoteattr(v.unit)}" if v.type == "Real" else ""
        lines.append(
            f'    <{FMI3_TYPE[v.type]} name={quoteattr(v.name)} valueReference="{v.vr}"'
            f' causality="{v.causality}" variability="{v.variability}"{initial}{_xml_start(v)}{unit}'
            f" description={quoteattr(v.description)}/>"
        )
    return [*lines, "  </ModelVariables>", ""]


def _xml3_structure(variables: tuple[FmuVar, ...], no_feedthrough: frozenset[str] = frozenset()) -> list[str]:
    """Every output is an output and an initial unknown, by value reference; the outputs in
    `no_feedthrough` depend on no input."""
    outputs = [v for v in variables if v.causality == "output"]
    return [
        "  <ModelStructure>",
        *[f'    <Output valueReference="{v.vr}"{_dependencies(v, no_feedthrough)}/>' for v in outputs],
        *[f'    <InitialUnknown valueReference="{v.vr}"/>' for v in outputs],
        "  </ModelStructure>",
        "",
    ]


def model_description_xml_fmi3(
    identifier: str,
    variables: tuple[FmuVar, ...],
    token: str,
    description: str,
    generation_tool: str = "quadftc",
    step_size: float = INNER_PERIOD_S,
    stop_time: float = FLIGHT_S,
    no_feedthrough: frozenset[str] = frozenset(),
) -> str:
    """FMI 3.0 Co-Simulation modelDescription.xml from the same table as the FMI 2.0 one (the
    sources are listed in sources/buildDescription.xml, FMI 3.0's place for them)."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="3.0"',
        f"  modelName={quoteattr(identifier)}",
        f"  instantiationToken={quoteattr(token)}",
        f"  description={quoteattr(description)}",
        f"  generationTool={quoteattr(generation_tool)}",
        '  variableNamingConvention="flat">',
        "",
        f"  <CoSimulation modelIdentifier={quoteattr(identifier)}",
        '    canHandleVariableCommunicationStepSize="true" hasEventMode="false"',
        '    canGetAndSetFMUState="false" canSerializeFMUState="false"',
        '    providesDirectionalDerivatives="false" providesAdjointDerivatives="false"',
        '    canBeInstantiatedOnlyOncePerProcess="false" needsExecutionTool="false"/>',
        "",
        *_xml_units(variables),
        *_xml_logging_and_experiment(step_size, stop_time),
        *_xml3_variables(variables),
        *_xml3_structure(variables, no_feedthrough),
        "</fmiModelDescription>",
        "",
    ]
    return "\n".join(lines)


def build_description_xml(identifier: str, source_files: list[str]) -> str:
    """sources/buildDescription.xml of an FMI 3.0 FMU: one source file set, the model's C files."""
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f"  <BuildConfiguration modelIdentifier={quoteattr(identifier)}>",
            '    <SourceFileSet language="C99">',
            *[f"      <SourceFile name={quoteattr(name)}/>" for name in source_files],
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


def variables_header(identifier: str, variables: tuple[FmuVar, ...], guid: str) -> str:
    """variables.h: identifier, GUID, the vr_* enum and the table of types and start values."""
    guard = "QUADFTC_VARIABLES_H"
    out = [
        "/* GENERATED by quadftc/plant/fmu_gen.py from the variable table; do not edit. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f'#define MODEL_IDENTIFIER "{identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define N_VARIABLES {len(variables)}",
        "",
        "enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN };",
        "enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_CALCULATED_PARAMETER };",
        "enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_CONTINUOUS, VARIABILITY_DISCRETE };",
        "",
        "typedef struct {",
        "    const char *name;",
        "    int type, causality, variability;",
        "    double start; /* 0 for calculated outputs */",
        "} VariableInfo;",
        "",
        "/* value references */",
        "enum {",
        *[f"    {v.c_name} = {v.vr}, /* {v.unit}: {v.description.replace('*/', '* /')} */" for v in variables],
        "};",
        "",
        "static const VariableInfo VARIABLES[N_VARIABLES] = {",
    ]
    for v in variables:
        start = _num(v.start) if v.start is not None else "0.0"
        name = v.name.replace("\\", "\\\\").replace('"', '\\"')
        out.append(
            f'    {{"{name}", {_C_TYPE[v.type]}, {_C_CAUSALITY[v.causality]}, '
            f"{_C_VARIABILITY[v.variability]}, {start}}},"
        )
    out += ["};", "", f"#endif /* {guard} */", ""]
    return "\n".join(out)


def _c_matrix(rows: tuple[tuple[float, ...], ...]) -> str:
    return "{" + ", ".join("{" + ", ".join(_num(float(c)) for c in row) + "}" for row in rows) + "}"


def allocation_header(const: tuple[tuple[float, ...], ...], per_l: tuple[tuple[float, ...], ...]) -> str:
    """allocation.h: allocation_matrix(l, M) forms M = const + l per_l (eq. (2), 4 x 4).

    The FMU takes l as a parameter at run time, so the header carries the coefficients of l per
    entry, not numbers. With coefficients in {0, +-1} and one of each pair zero, every entry is
    exactly c or +-l, the same doubles as quadftc.params.QuadrotorParams.allocation.
    """
    shape = [len(row) for row in (*const, *per_l)]
    if len(const) != 4 or len(per_l) != 4 or shape != [4] * 8:
        raise ValueError("the allocation matrix of eq. (2) is 4 x 4")
    guard = "QUADFTC_ALLOCATION_H"
    return "\n".join(
        [
            "/* GENERATED by quadftc/plant/fmu_gen.py from quadftc/params.py; do not edit. */",
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            "/* eq. (2): [T, tau_x, tau_y, tau_z] = M [T1..T4] with M = ALLOCATION_CONST + l ALLOCATION_PER_L */",
            "static inline void allocation_matrix(double l, double M[4][4]) {",
            f"    static const double ALLOCATION_CONST[4][4] = {_c_matrix(const)};",
            f"    static const double ALLOCATION_PER_L[4][4] = {_c_matrix(per_l)};",
            "    int i, j;",
            "    for (i = 0; i < 4; i++)",
            "        for (j = 0; j < 4; j++) M[i][j] = ALLOCATION_CONST[i][j] + l * ALLOCATION_PER_L[i][j];",
            "}",
            "",
            f"#endif /* {guard} */",
            "",
        ]
    )
