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
import re
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from mm_drake.limits import DISTURBANCE_BOUND_FACTOR, check_impedance_gains
from mm_drake.params import (
    HardwareParams,
    ImpedanceParams,
    MacroControlParams,
    RobotParams,
    WorkpieceParams,
    validate,
)
from mm_drake.params.base import (
    FINITE,
    NONNEGATIVE,
    POSITIVE,
    check_data,
    check_type,
    field_types,
    param,
)
from mm_drake.params.compute import ComputeConfig
from mm_drake.params.hardware import check_brake_stability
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

    def __post_init__(self) -> None:
        types_ = field_types(Scenario)
        for f in dataclasses.fields(self):
            try:
                check_type(f.name, getattr(self, f.name), types_[f.name])
            except ValueError as error:
                raise TypeError(f"Scenario: {error}") from None

    def _validate_extra(self, prefix: str) -> None:
        check_name(f"{prefix}name", self.name)
        for i, phase in enumerate(self.impedance_schedule):
            validate(phase, prefix=f"{prefix}impedance_schedule[{i}].")
        check_windows(self, prefix)
        check_path_on_workpiece(self, prefix)
        check_disturbance(self, prefix)
        check_brake_stability(
            self.hardware.brakes,
            self.robot.macro.gear_ratio,
            self.robot.macro.rotor_inertia,
            self.time_step,
            prefix=f"{prefix}hardware.brakes.",
        )
        gains = [(f"{prefix}impedance", self.impedance)]
        gains += [
            (f"{prefix}impedance_schedule[{i}]", phase)
            for i, phase in enumerate(self.impedance_schedule)
        ]
        for where, group in gains:
            check_impedance_gains(
                where,
                group.mass,
                group.damping,
                group.stiffness,
                robot=self.robot,
                period=self.impedance.force_period,
                desired_force=self.task.desired_force_N,
                stability=self.impedance.refuse_unstable_gains,
            )


NAME_PATTERN = re.compile(r"[A-Za-z0-9_+-][A-Za-z0-9_.+ -]{0,99}")
"""A scenario name: it names the default run folder out/<name>, so it is one folder name
(letters, digits, ``_ . + -`` and spaces, at most 100 characters, no leading dot, no
path separator)."""


def check_name(path: str, name: str) -> None:
    """Refuses a scenario name that is not one plain folder name (see NAME_PATTERN).

    Raises:
      ValueError: naming ``path`` and what a name may hold.
    """
    if not NAME_PATTERN.fullmatch(name) or ".." in name:
        raise ValueError(
            f"{path} = {name!r}: must be a plain name of 1 to 100 letters, digits, '_', '.', "
            "'+', '-' or spaces, not starting with '.', without '/', '\\' or '..'"
        )


WINDOW_START_FIELDS = ("start", "start_s", "time")
"""Field names that start an event or a schedule phase in time (or place an instantaneous
event, such as an encoder glitch's ``time``), s; every such field of any
dataclass in a scenario is checked against the run's duration by :func:`check_windows`."""


def _has_defaults(obj) -> bool:
    """True if the dataclass ``obj`` equals an instance made with its defaults."""
    try:
        return bool(obj == type(obj)())
    except (TypeError, ValueError):  # a field without a default, or arrays compared
        return False


def _windows(obj, path: str, in_list: bool):
    """(dotted path, start) of every event start in ``obj``, recursively; a dataclass outside
    a list that still has its class's defaults is no event (nothing was asked of it)."""
    if not dataclasses.is_dataclass(obj):
        return
    if not in_list and _has_defaults(obj):
        return
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        where = f"{path}{f.name}"
        if f.name in WINDOW_START_FIELDS and isinstance(value, int | float):
            yield where, float(value)
        elif dataclasses.is_dataclass(value):
            yield from _windows(value, f"{where}.", in_list=False)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                yield from _windows(item, f"{where}[{i}].", in_list=True)


def check_windows(scenario: "Scenario", prefix: str = "") -> None:
    """Refuses an event or a schedule phase that starts at or after the end of the run: every
    field named in WINDOW_START_FIELDS, in any dataclass of the scenario (faults in lists,
    the disturbance, the impedance schedule, and fields added later), must be below
    ``duration_s``.

    Raises:
      ValueError: naming the field, e.g. "disturbance.start_s = 5.0 s: must be < duration_s".
    """
    for f in dataclasses.fields(scenario):
        value = getattr(scenario, f.name)
        if dataclasses.is_dataclass(value):
            found = _windows(value, f"{prefix}{f.name}.", in_list=False)
        elif isinstance(value, list):
            found = (
                hit
                for i, item in enumerate(value)
                for hit in _windows(item, f"{prefix}{f.name}[{i}].", in_list=True)
            )
        else:
            continue
        for where, start in found:
            if not start < scenario.duration_s:
                raise ValueError(
                    f"{where} = {start} s: must be < duration_s = {scenario.duration_s} s "
                    "(it would start after the run ends)"
                )


def check_path_on_workpiece(scenario: "Scenario", prefix: str = "") -> None:
    """Refuses a tool path point off the work piece's top surface (``surfaces.uv_extent``)
    for the contact tasks.

    Raises:
      ValueError: naming ``task.path_uv[i]`` and the extent allowed.
    """
    from mm_drake.surfaces import uv_extent

    if scenario.task.kind in ("hold", "transfer"):
        return
    u_max, v_max = uv_extent(scenario.robot.workpiece)
    for i, (u, v) in enumerate(scenario.task.path_uv):
        if abs(u) > u_max or abs(v) > v_max:
            raise ValueError(
                f"{prefix}task.path_uv[{i}] = {[u, v]!r}: must lie on the "
                f"{scenario.robot.workpiece.kind}, |u| <= {u_max:g} m and |v| <= {v_max:g} m"
            )


def check_disturbance(scenario: "Scenario", prefix: str = "") -> None:
    """Refuses a push larger than DISTURBANCE_BOUND_FACTOR times the micro's force capacity.

    Raises:
      ValueError: naming ``disturbance.force_W`` and the bound.
    """
    force = math.hypot(*scenario.disturbance.force_W)
    bound = DISTURBANCE_BOUND_FACTOR * scenario.robot.micro.force_capacity
    if force > bound:
        raise ValueError(
            f"{prefix}disturbance.force_W = {scenario.disturbance.force_W!r}: |F| = {force:g} "
            f"N must be <= {bound:g} N ({DISTURBANCE_BOUND_FACTOR:g} times the micro's "
            "force capacity)"
        )


def check_scenario(scenario, name: str = "scenario") -> Scenario:
    """Refuses an argument that is not a valid Scenario (the Python API's entry points call
    it before Drake sees anything); returns it.

    Raises:
      TypeError: naming ``name`` if it is not a Scenario.
      ValueError: naming the first bad field (``validate``).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"{name}: must be a mm_drake.scenario.Scenario (load_scenario gives one), "
            f"got {type(scenario).__name__}"
        )
    validate(scenario)
    return scenario


def check_flags(**flags) -> None:
    """Refuses keyword arguments that must be True or False and are not.

    Raises:
      TypeError: naming the argument.
    """
    for name, value in flags.items():
        if not isinstance(value, bool):
            raise TypeError(f"{name}: must be True or False, got {value!r}")


def bundled_scenarios() -> dict[str, Path]:
    """Bundled scenario names and their files."""
    return {path.stem: path for path in sorted(SCENARIO_DIR.glob("*.yaml"))}


def _resolve(name_or_path: str) -> Path:
    if not isinstance(name_or_path, str | Path):
        raise TypeError(f"scenario: must be a scenario name or a .yaml path, got {name_or_path!r}")
    name_or_path = str(name_or_path)
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ValueError(f"{name_or_path}: scenario file does not exist (or is not a file)")
        return path
    bundled = bundled_scenarios()
    if name_or_path not in bundled:
        raise ValueError(
            f"unknown scenario {name_or_path!r}: choose one of {sorted(bundled)} or a .yaml path"
        )
    return bundled[name_or_path]


MAX_YAML_DEPTH = 20
"""Deepest nesting a scenario file may have (the dataclasses need 5 levels)."""
MAX_YAML_BYTES = 1_000_000
"""Largest scenario file read, bytes."""


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader that refuses a key given twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, str):
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} is not a string", key_node.start_mark
                )
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"duplicate key {key!r} (first at line {seen[key]})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def _yaml_error(source: str, error: yaml.YAMLError) -> ValueError:
    mark = getattr(error, "problem_mark", None)
    where = f" line {mark.line + 1}, column {mark.column + 1}:" if mark is not None else ""
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    context = getattr(error, "context", None)
    if context:
        problem = f"{context}, {problem}"
    if "\\t" in problem:
        problem += " (a tab: indent YAML with spaces)"
    return ValueError(f"{source}:{where} {problem}")


def parse_yaml(text: str, source: str):
    """YAML text as plain data, strictly: no tags (``!tag``), no anchors or aliases (``&a``,
    ``*a``: no expansion bombs), no duplicate keys, no nesting deeper than MAX_YAML_DEPTH,
    one document.

    Raises:
      ValueError: starting with ``source`` (a file name or the --set text) and the line.
    """
    try:
        depth = 0
        for token in yaml.scan(text, Loader=yaml.SafeLoader):
            if isinstance(token, yaml.TagToken | yaml.AnchorToken | yaml.AliasToken):
                line = token.start_mark.line + 1
                what = "tags" if isinstance(token, yaml.TagToken) else "anchors and aliases"
                raise ValueError(f"{source}: line {line}: YAML {what} are not allowed")
            if isinstance(
                token,
                yaml.FlowSequenceStartToken
                | yaml.FlowMappingStartToken
                | yaml.BlockMappingStartToken
                | yaml.BlockSequenceStartToken,
            ):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise ValueError(
                        f"{source}: line {token.start_mark.line + 1}: nested deeper than "
                        f"{MAX_YAML_DEPTH} levels"
                    )
            elif isinstance(
                token, yaml.FlowSequenceEndToken | yaml.FlowMappingEndToken | yaml.BlockEndToken
            ):
                depth -= 1
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.YAMLError as error:
        raise _yaml_error(source, error) from None
    except RecursionError:
        raise ValueError(f"{source}: nested too deeply") from None


def _read_yaml(path: Path):
    try:
        if path.stat().st_size > MAX_YAML_BYTES:
            raise ValueError(f"{path}: larger than {MAX_YAML_BYTES} bytes, not a scenario")
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not UTF-8 text") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot be read ({error.strerror})") from None
    return parse_yaml(text, str(path))


def _load_data(data: dict, defaults: Scenario | None = None) -> Scenario:
    if not isinstance(data, dict):
        raise ValueError(f"scenario: must be a mapping of Scenario's fields, got {data!r}")
    check_data(Scenario, data)
    try:
        scenario = yaml_load_typed(
            schema=Scenario, data=yaml.safe_dump(data), defaults=defaults or Scenario()
        )
    except (RuntimeError, ValueError, TypeError, AssertionError) as error:
        raise ValueError(f"scenario: {error}") from error
    validate(scenario)
    return scenario


def default_scenario(overrides: list[str] | None = None) -> Scenario:
    """The default Scenario with ``key.path=value`` overrides applied and validated."""
    data: dict = {}
    for override in overrides or []:
        _apply_override(data, override)
    return _load_data(data)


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
    data = _read_yaml(path)
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the top level must be a mapping of Scenario's fields")
    data.setdefault("name", path.stem)
    if overrides is not None and (
        isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides)
    ):
        raise TypeError(f"overrides: must be a list of 'key.path=value' strings, got {overrides!r}")
    for override in overrides or []:
        _apply_override(data, override)
    return _load_data(data)


def _apply_override(data: dict, override: str) -> None:
    """Sets ``data[a][b][c] = value`` for ``a.b.c=value`` (value parsed as YAML)."""
    if "=" not in override:
        raise ValueError(f"--set {override!r}: expected key.path=value")
    key, text = override.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not all(parts):
        raise ValueError(f"--set {override!r}: empty key (expected key.path=value)")
    value = parse_yaml(text, f"--set {key}")
    node = data
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            where = ".".join(parts[: i + 1])
            raise ValueError(f"{where}: is not a mapping, so --set {key} cannot set a field in it")
        node = child
    node[parts[-1]] = value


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
