"""Scenarios: one YAML file per task, loaded into typed dataclasses.

A scenario is read with Drake's ``yaml_load_typed`` (unknown keys are refused) and every value
is then validated with an error that names the field. Bundled scenarios live in
``mm_drake/scenarios/*.yaml``; ``load_scenario`` takes a bundled name or a path, and
``--set key.path=value`` overrides (``apply_overrides``) go through the same validation.
``dump_scenario`` writes a resolved scenario back as YAML (a run folder's scenario.yaml), and
``scenario_json_schema`` gives the JSON Schema of a scenario file (``mm-drake schema``).
"""

import dataclasses
import math
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from mm_drake.params import (
    HardwareParams,
    ImpedanceParams,
    MacroControlParams,
    RobotParams,
    WorkpieceParams,
    validate,
)
from mm_drake.params.base import FINITE, NONNEGATIVE, POSITIVE, param
from mm_drake.params.compute import ComputeConfig
from mm_drake.params.planner import PlannerParams
from mm_drake.params.safety import SafetyParams

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"

QUICK_TASK_OVERRIDES = (
    "task.start_hold_s=0.02",
    "task.approach_s=0.15",
    "task.press_s=0.05",
    "task.path_uv=[[0.0, 0.0], [0.005, 0.0]]",
    "task.ramp_s=0.05",
    "task.leave_s=0.1",
    "duration_s=0.5",
)
"""``--set`` overrides that squeeze a contact task into half a second (a 0.15 s approach, a
5 mm slide), for smoke tests and the tutorials' short runs; the hurried approach touches hard,
so its force figures are not the task's."""

TASK_KINDS = ("approach_slide_leave", "polish", "deburr", "hold", "transfer")


@dataclasses.dataclass
class ImpedancePhase:
    """A change of target impedance from ``start_s`` on (the controller smooths the step)."""

    start_s: float = param(0.0, unit="s", check=NONNEGATIVE, source="scenario input")
    mass: list[float] = param([0.1, 0.1, 0.1], unit="kg", size=3, source="scenario input")
    damping: list[float] = param([14.0, 14.0, 14.0], unit="N*s/m", size=3, source="scenario input")
    stiffness: list[float] = param(
        [1000.0, 1000.0, 1000.0], unit="N/m", size=3, source="scenario input"
    )


@dataclasses.dataclass
class TaskConfig:
    """What the tool does (paper Figure 8): approach, touch, slide along a path, leave.

    The path is a list of surface coordinates (u, v) (see ``mm_drake.surfaces``); the tool moves
    along the straight legs between them at ``speed_m_s`` with smooth ramps.
    """

    kind: str = "approach_slide_leave"
    desired_force_N: float = param(
        10.0,
        unit="N",
        check=NONNEGATIVE,
        upper=29.4,
        source="scenario input; at most the micro's 3 kg force capacity (§1)",
    )
    path_uv: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[-0.08, 0.0], [0.08, 0.0]]
    )
    start_height_m: float = param(
        0.03, unit="m", source="assumption: pad 3 cm above the surface before the approach"
    )
    start_hold_s: float = param(
        0.3, unit="s", check=NONNEGATIVE, source="assumption: let the servos settle first"
    )
    approach_s: float = param(
        0.8,
        unit="s",
        source="assumption: a min-jerk approach over 0.8 s; the pad touches "
        "at a few cm/s so the first-touch peak stays below 1.5 F_d",
    )
    press_s: float = param(
        0.5, unit="s", check=NONNEGATIVE, source="assumption: dwell in contact before sliding"
    )
    speed_m_s: float = param(
        0.05,
        unit="m/s",
        upper=0.5,
        source="requirement: 'at least 0.15 m at 50 mm/s' for the slide of Figure 8",
    )
    ramp_s: float = param(0.3, unit="s", source="assumption: smooth speed ramps at each leg's ends")
    leave_s: float = param(0.6, unit="s", source="assumption: min-jerk lift-off")
    edge_force_N: float = param(
        0.0,
        unit="N",
        check=NONNEGATIVE,
        upper=29.4,
        source="scenario input (deburr): force into the raised edge, along +x_W",
    )

    def _validate_extra(self, prefix: str) -> None:
        if self.kind not in TASK_KINDS:
            raise ValueError(f"{prefix}kind = {self.kind!r}: must be one of {TASK_KINDS}")
        if not self.path_uv:
            raise ValueError(f"{prefix}path_uv: needs at least one point")
        for i, point in enumerate(self.path_uv):
            if len(point) != 2 or not all(math.isfinite(x) for x in point):
                raise ValueError(f"{prefix}path_uv[{i}] = {point!r}: must be 2 finite numbers (m)")


@dataclasses.dataclass
class DisturbanceConfig:
    """An external force pulse on the tool (a person pushing it, a knock)."""

    force_W: list[float] = param(
        [0.0, 0.0, 0.0], unit="N", size=3, check=FINITE, source="scenario input"
    )
    start_s: float = param(0.0, unit="s", check=NONNEGATIVE, source="scenario input")
    duration_s: float = param(0.0, unit="s", check=NONNEGATIVE, source="scenario input")


@dataclasses.dataclass
class Scenario:
    """One run of the robot: the mechanism and work piece, the plant step, the hardware, the
    impedance law (``impedance.mass``/``damping``/``stiffness`` per world axis and its rates),
    its schedule, the task, a disturbance, the macro's controllers, the planner, the compute
    partition and the safety monitor's thresholds."""

    name: str = "unnamed"
    description: str = ""
    duration_s: float = param(4.0, unit="s", upper=600.0, source="scenario input")
    robot: RobotParams = dataclasses.field(default_factory=RobotParams)
    time_step: float = param(
        5.0e-4,
        unit="s",
        upper=0.01,
        source="assumption: the plant's discrete step, 2 kHz, the rate of the fastest "
        "control group (a SAP step of the contact model takes about 70 us)",
    )
    hardware: HardwareParams = dataclasses.field(default_factory=HardwareParams)
    impedance: ImpedanceParams = dataclasses.field(default_factory=ImpedanceParams)
    impedance_schedule: list[ImpedancePhase] = dataclasses.field(default_factory=list)
    task: TaskConfig = dataclasses.field(default_factory=TaskConfig)
    disturbance: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    macro_control: MacroControlParams = dataclasses.field(default_factory=MacroControlParams)
    planner: PlannerParams = dataclasses.field(default_factory=PlannerParams)
    compute: ComputeConfig = dataclasses.field(default_factory=ComputeConfig)
    safety: SafetyParams = dataclasses.field(default_factory=SafetyParams)

    def _validate_extra(self, prefix: str) -> None:
        for i, phase in enumerate(self.impedance_schedule):
            validate(phase, prefix=f"{prefix}impedance_schedule[{i}].")


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenario names and their files."""
    return {path.stem: path for path in sorted(SCENARIO_DIR.glob("*.yaml"))}


def _resolve(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ValueError(f"scenario file {name_or_path!r} does not exist")
        return path
    bundled = bundled_scenarios()
    if name_or_path not in bundled:
        raise ValueError(
            f"unknown scenario {name_or_path!r}: choose one of {sorted(bundled)} or a .yaml path"
        )
    return bundled[name_or_path]


def _load_data(data: dict, defaults: Scenario | None = None) -> Scenario:
    try:
        scenario = yaml_load_typed(
            schema=Scenario, data=yaml.safe_dump(data), defaults=defaults or Scenario()
        )
    except RuntimeError as error:
        raise ValueError(f"scenario: {error}") from error
    validate(scenario)
    return scenario


def scenario_from_dict(data: dict) -> Scenario:
    """A validated Scenario from plain data (e.g. the ``scenario`` entry of a summary.json)."""
    return _load_data(data)


def load_scenario(name_or_path: str, overrides: list[str] | None = None) -> Scenario:
    """Loads a bundled scenario by name (or a YAML file by path), applies ``key.path=value``
    overrides and validates every field.

    Raises:
      ValueError: naming the unknown scenario, unknown key or bad field.
    """
    path = _resolve(name_or_path)
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {path}: the top level must be a mapping")
    data.setdefault("name", path.stem)
    for override in overrides or []:
        _apply_override(data, override)
    return _load_data(data)


def _apply_override(data: dict, override: str) -> None:
    """Sets ``data[a][b][c] = value`` for ``a.b.c=value`` (value parsed as YAML)."""
    if "=" not in override:
        raise ValueError(f"override {override!r}: expected key.path=value")
    key, text = override.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ValueError(f"override {override!r}: empty key")
    node = data
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ValueError(f"override {override!r}: {part!r} is not a mapping")
        node = child
    node[parts[-1]] = yaml.safe_load(text)


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as YAML, every field written out; ``load_scenario`` of the
    written file gives the same scenario."""
    return yaml_dump_typed(scenario)


SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
"""The JSON Schema dialect ``scenario_json_schema`` writes."""
_ENUMS = {
    (TaskConfig, "kind"): TASK_KINDS,
    (WorkpieceParams, "kind"): WorkpieceParams.KINDS,
}
"""String fields with a fixed set of values."""


def _number_schema(meta: dict) -> dict:
    schema: dict = {"type": "number"}
    if meta.get("check") == POSITIVE:
        schema["exclusiveMinimum"] = 0
    elif meta.get("check") == NONNEGATIVE:
        schema["minimum"] = 0
    if meta.get("upper") is not None:
        schema["maximum"] = meta["upper"]
    return schema


def _type_schema(annotation, meta: dict) -> dict:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return {"anyOf": [_type_schema(arg, meta) for arg in typing.get_args(annotation)]}
    if annotation is type(None):
        return {"type": "null"}
    if dataclasses.is_dataclass(annotation):
        return _dataclass_schema(annotation)
    if origin is list:
        (item,) = typing.get_args(annotation)
        schema = {"type": "array", "items": _type_schema(item, meta)}
        if meta.get("size") is not None and typing.get_origin(item) is not list:
            schema["minItems"] = schema["maxItems"] = meta["size"]
        return schema
    if annotation is bool:
        return {"type": "boolean"}
    if annotation is int:
        schema = _number_schema(meta)
        schema["type"] = "integer"
        return schema
    if annotation is float:
        return _number_schema(meta)
    if annotation is str:
        return {"type": "string"}
    raise TypeError(f"scenario_json_schema: no JSON Schema for the type {annotation!r}")


def _plain(value):
    """A field's default as plain JSON data."""
    if dataclasses.is_dataclass(value):
        return dataclasses.asdict(value)
    if isinstance(value, list):
        return [_plain(item) for item in value]
    return value


def _dataclass_schema(cls) -> dict:
    hints = typing.get_type_hints(cls)
    properties = {}
    defaults = cls()
    for f in dataclasses.fields(cls):
        schema = _type_schema(hints[f.name], dict(f.metadata))
        if (cls, f.name) in _ENUMS:
            schema["enum"] = list(_ENUMS[(cls, f.name)])
        text = []
        if f.metadata.get("unit"):
            text.append(f"unit: {f.metadata['unit']}")
        if f.metadata.get("source"):
            text.append(f"source: {f.metadata['source']}")
        if text:
            schema["description"] = "; ".join(text)
        default = getattr(defaults, f.name)
        if not dataclasses.is_dataclass(default):
            schema["default"] = _plain(default)
        properties[f.name] = schema
    out = {"type": "object", "properties": properties, "additionalProperties": False}
    doc = (cls.__doc__ or "").strip()
    if doc:
        out["description"] = " ".join(doc.split())
    return out


def scenario_json_schema() -> dict:
    """The JSON Schema of a scenario file, made from the Scenario dataclasses: every key, its
    type, range, unit, default and provenance; unknown keys are refused, as by the loader."""
    schema = _dataclass_schema(Scenario)
    schema["$schema"] = SCHEMA_DIALECT
    schema["title"] = "mm_drake scenario"
    return schema
