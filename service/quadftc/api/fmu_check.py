"""Check an uploaded FMU in a child process: `python -m quadftc.api.fmu_check FMU [MAPPING.json]`.

An FMU is native code: loading one may crash the process that loads it, so the service never loads
an uploaded FMU into itself. This child validates the model description
(fmpy.validation.validate_fmu), loads the FMU through the plant runner with the mapping (which
refuses an FMU lacking a signal with a MappingError) and prints one JSON line:
{"ok": bool, "problems": [...], "info": {...}}. Exit status 0 when accepted, 1 when refused.
"""

from __future__ import annotations

import json
import sys


def check(fmu: str, mapping: str | None) -> dict:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    problems = [str(p) for p in validate_fmu(fmu)]
    if problems:
        return {"ok": False, "problems": ["modelDescription.xml: " + p for p in problems], "info": {}}
    md = read_model_description(fmu)
    info = {
        "model_name": md.modelName,
        "fmi_version": md.fmiVersion,
        "guid": md.guid,
        "generation_tool": md.generationTool,
        "variables": len(md.modelVariables),
    }
    if md.coSimulation is None:
        return {"ok": False, "problems": ["not a co-simulation FMU (no <CoSimulation> element)"], "info": info}
    from quadftc.plant.fmi_api import VERSIONS

    if md.fmiVersion not in VERSIONS:
        flies = " and ".join(VERSIONS)
        return {"ok": False, "problems": [f"FMI {md.fmiVersion}: the plant runner flies FMI {flies}"], "info": info}

    from quadftc.plant.interface import MappingError, PlantError
    from quadftc.plant.mapping import parameter_values
    from quadftc.plant.runner import FmuPlant

    try:
        plant = FmuPlant(fmu, mapping=mapping)
    except MappingError as exc:
        return {"ok": False, "problems": [f"mapping: {exc}"], "info": info}
    except PlantError as exc:
        return {"ok": False, "problems": [f"the FMU could not be loaded: {exc}"], "info": info}
    binding = plant.binding
    info["missing_inputs"] = list(binding.missing_disturbance_inputs())
    info["missing_initial"] = list(binding.missing_initial_state())
    info["parameters"] = parameter_values(md, binding)  # the vehicle's nominal m, l, g, I as the FMU states them
    close = getattr(plant, "close", None)
    if close:
        close()
    start = [s for s in info["missing_initial"] if s[:2] in ("p0", "v0")]
    if start:
        # every run starts somewhere: off the origin, or moving, unless the FMU can be told where
        return {
            "ok": False,
            "problems": [
                f"mapping: no initial-state parameters {', '.join(start)}: a run could only start at rest "
                "at the origin; map the FMU's parameters for the start position and velocity to them"
            ],
            "info": info,
        }
    return {"ok": True, "problems": [], "info": info}


def main(argv: list[str]) -> int:
    if len(argv) not in (1, 2):
        print("usage: python -m quadftc.api.fmu_check FMU [MAPPING.json]", file=sys.stderr)
        return 2
    try:
        result = check(argv[0], argv[1] if len(argv) == 2 else None)
    except Exception as exc:  # a broken FMU may break fmpy in any way: report it as a refusal
        result = {"ok": False, "problems": [f"{type(exc).__name__}: {exc}"], "info": {}}
    print(json.dumps(result))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
