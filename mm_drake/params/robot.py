"""Parameters of the mechanism: the micro manipulator, its tool, the macro arm, the work pieces.

Frames (Drake monogram notation):
  W  world, z up.
  F  macro flange frame, z_F along the macro's last (wrist) axis of approach, pointing out of
     the flange towards the tool.
  M  micro frame: origin at the micro's workspace centre (the tip position at theta = 0),
     rigidly fixed to F, with z_M = z_F (the tool axis) and x_M, y_M the other two micro axes.

Micro geometry (paper §1.1, Figures 3 and 4), one branch k per axis e_k of M:
  the actuator arm of length A_k turns about a pivot C_k by theta_k; its end is
      P_k(theta_k) = C_k + A_k (sin(theta_k) e_k + cos(theta_k) r_k),
  where r_k is the arm's direction at theta_k = 0. A link of length L_k joins P_k to the tip
  (universal joint at P_k, ball joint at the tip), lying along e_k at the centre:
      P_k(0) = -L_k e_k,  so  C_k = -L_k e_k - A_k r_k.
  The tip translates at constant orientation (the parallel 5-bar); see
  ``mm_drake.kinematics.micro_geometry`` for the vectors.
"""

import dataclasses
import math

from mm_drake.limits import check_density, check_gyration
from mm_drake.params.base import FINITE, NONNEGATIVE, param

_ASSUMED = "assumption: "


@dataclasses.dataclass
class MicroParams:
    """The 3-DOF translational closed-chain micro manipulator (paper §1, §1.1, §1.2)."""

    arm_length: list[float] = param(
        [0.10, 0.10, 0.10],
        unit="m",
        size=3,
        source=_ASSUMED + "A_k of §1.1; 0.10 m makes the 3 kg (29.4 N) capacity need 2.9 N*m "
        "of direct-drive torque and keeps the branch inside the 19 x 17.8 cm cross-section",
    )
    link_length: list[float] = param(
        [0.15, 0.15, 0.15],
        unit="m",
        size=3,
        source=_ASSUMED + "L_k of §1.1; with links within 10 deg of centre the transverse travel "
        "is L sin(10 deg) = 26 mm, a 5 cm workspace cube that fits the paper's envelope",
    )
    max_link_angle_deg: float = param(
        10.0,
        unit="deg",
        upper=45.0,
        source="paper §1.1: 'the links rarely rotate beyond 10 degrees from the center position'",
    )
    workspace_half_width: float = param(
        0.025,
        unit="m",
        source="derived: L sin(10 deg) = 26 mm rounded down, so every tip in the cube keeps "
        "each link within about 10 deg of centre (checked by tests/kinematics)",
    )
    stage_mass: list[float] = param(
        [0.02, 0.02, 0.09],
        unit="kg",
        size=3,
        source=_ASSUMED + "masses of the parallel-bar stages carried along x_M, y_M and of the "
        "tip carriage (z_M); the stacking gives §1.2's 'different masses along each cartesian "
        "axis', and with the spindle and arms the task-space tip mass is about 250 g (§1)",
    )
    arm_inertia: list[float] = param(
        [9.0e-4, 9.0e-4, 9.0e-4],
        unit="kg*m^2",
        size=3,
        source=_ASSUMED + "I_M of §1.2: direct-drive rotor plus arm about the pivot; reflects "
        "to I/A^2 = 90 g at the tip, the rest of the 250 g tip inertia of §1",
    )
    arm_mass: list[float] = param(
        [0.35, 0.35, 0.35],
        unit="kg",
        size=3,
        source=_ASSUMED + "moving arm mass; its centre of mass sits at the pivot (a "
        "counterbalanced arm), so it adds inertia but no gravity torque",
    )
    flex_bearing_stiffness: list[float] = param(
        [2.0, 2.0, 2.0],
        unit="N*m/rad",
        size=3,
        source=_ASSUMED + "K_F of §1.2, limited-angle flex pivot sized for +/-20 deg; "
        "2 N*m/rad gives 0.7 N*m at full stroke, compensated in the control law (§1)",
    )
    flex_bearing_damping: list[float] = param(
        [2.0e-3, 2.0e-3, 2.0e-3],
        unit="N*m*s/rad",
        size=3,
        check=NONNEGATIVE,
        source=_ASSUMED + "material damping of a flex pivot; §1 says the bearings have "
        "'virtually no friction'",
    )
    torque_limit: list[float] = param(
        [5.0, 5.0, 5.0],
        unit="N*m",
        size=3,
        source=_ASSUMED + "peak direct-drive torque; 2.9 N*m for the 3 kg force of §1 plus "
        "spring, gravity and acceleration headroom",
    )
    arm_angle_limit_deg: float = param(
        20.0,
        unit="deg",
        upper=45.0,
        source=_ASSUMED + "stroke of the limited-angle flex pivots (§1); the corners of the "
        "workspace cube need |theta| of about 17 deg, the stops sit beyond them",
    )
    arm_velocity_limit: float = param(
        10.0,
        unit="rad/s",
        source=_ASSUMED + "direct-drive arm speed; 1 m/s at the arm end for A = 0.1 m, far "
        "above polishing speeds",
    )
    stage_travel: float = param(
        0.04,
        unit="m",
        source=_ASSUMED + "hard stops of the model's translational stages along each micro axis; "
        "beyond A sin(arm_angle_limit) = 34 mm so the arm stops engage first",
    )
    stage_gyration_radius: float = param(
        0.03,
        unit="m",
        source=_ASSUMED + "radius of gyration of each stage body (I = m rho^2 about every axis); "
        "it matters only when the macro turns the micro",
    )
    total_mass: float = param(6.3, unit="kg", source="paper §1: 'the weight is 6.3 kilograms'")
    envelope: list[float] = param(
        [0.19, 0.178, 0.355],
        unit="m",
        size=3,
        source="paper §1: 35.5 x 19 x 17.8 cm; the long side taken along the tool axis z_M",
    )
    flange_to_centre: float = param(
        0.20,
        unit="m",
        source=_ASSUMED + "distance along z_F from the macro flange to the workspace centre; "
        "the arms' pivots sit between the flange and the centre",
    )
    force_capacity: float = param(
        29.42, unit="N", source="paper §1: 'a maximum payload (i.e. force exertion) of 3 kg'"
    )

    def tip_mass_per_axis(self, spindle_mass: float) -> list[float]:
        """Translational mass carried along x_M, y_M, z_M by the stacked stages, kg."""
        x, y, z = self.stage_mass
        return [x + y + z + spindle_mass, y + z + spindle_mass, z + spindle_mass]

    def _validate_extra(self, prefix: str) -> None:
        for k, (a, link) in enumerate(zip(self.arm_length, self.link_length, strict=True)):
            if a >= link:
                raise ValueError(
                    f"{prefix}arm_length[{k}] = {a} must be < link_length[{k}] = {link} m"
                )
        reach = min(self.link_length) * math.sin(math.radians(self.max_link_angle_deg))
        if self.workspace_half_width > reach:
            raise ValueError(
                f"{prefix}workspace_half_width = {self.workspace_half_width} m must be <= "
                f"L sin(max_link_angle) = {reach:.4f} m"
            )
        volume = math.prod(self.envelope)
        check_density(f"{prefix}total_mass", self.total_mass, volume, "the micro's envelope")
        for k, (inertia, mass, arm) in enumerate(
            zip(self.arm_inertia, self.arm_mass, self.arm_length, strict=True)
        ):
            check_gyration(
                f"{prefix}arm_inertia[{k}]", inertia, mass, arm, f"an arm of arm_length[{k}]"
            )


@dataclasses.dataclass
class ToolParams:
    """The spindle at the micro tip: it spins about z_M and carries a spherical pad."""

    spindle_mass: float = param(
        0.05, unit="kg", source=_ASSUMED + "small polishing spindle rotor and pad holder"
    )
    spindle_inertia: float = param(
        2.0e-5, unit="kg*m^2", source=_ASSUMED + "rotor of 0.05 kg, radius 2.8 cm, about z_M"
    )
    tool_length: float = param(
        0.06,
        unit="m",
        source=_ASSUMED + "tip (ball joint centre) to the pad centre along z_M",
    )
    pad_radius: float = param(
        0.010,
        unit="m",
        source=_ASSUMED + "spherical polishing pad; a sphere touches a surface "
        "on the spin axis when the tool is normal to it, so spinning adds no sliding friction",
    )
    speed: float = param(
        50.0,
        unit="rad/s",
        check=NONNEGATIVE,
        source=_ASSUMED + "spindle speed (480 rpm); §1 'the tip of the micro robot spins "
        "continuously'",
    )
    torque_limit: float = param(0.2, unit="N*m", source=_ASSUMED + "small spindle motor")
    speed_gain: float = param(
        0.02,
        unit="N*m*s/rad",
        source=_ASSUMED + "the spindle's own speed-mode amplifier (tachometer feedback, not "
        "the robot controller): 0.2 N*m at 10 rad/s of speed error, a 1 ms time constant "
        "on the 2e-5 kg*m^2 rotor",
    )
    max_speed: float = param(
        100.0, unit="rad/s", source=_ASSUMED + "spindle speed limit, twice the working speed"
    )
    pad_stiffness: float = param(
        2.0e4,
        unit="N/m",
        source=_ASSUMED + "point-contact stiffness of the compliant polishing pad (foam on a "
        "hub): 1 mm of squeeze at 20 N",
    )
    pad_dissipation: float = param(
        20.0,
        unit="s/m",
        check=NONNEGATIVE,
        source=_ASSUMED + "Hunt-Crossley dissipation of the pad, a well-damped foam",
    )
    pad_friction: float = param(
        0.3,
        unit="-",
        upper=2.0,
        source=_ASSUMED + "Coulomb friction of a polishing pad on metal",
    )


@dataclasses.dataclass
class MacroParams:
    """The 5-DOF PUMA-like macro arm (paper §1, Figure 2). Joint order: waist, shoulder, elbow,
    wrist roll, wrist pitch (the first five PUMA joints, §1)."""

    shoulder_height: float = param(
        0.66, unit="m", source=_ASSUMED + "PUMA 560 pedestal height (0.66 m) [3]"
    )
    shoulder_offset: float = param(
        0.15,
        unit="m",
        source=_ASSUMED + "PUMA-like lateral offset of the shoulder, cancelled at the elbow so "
        "the wrist centre lies in the waist plane (simple closed-form IK, §1 [4])",
    )
    upper_arm_length: float = param(
        0.45, unit="m", source="paper §1: 1 m reach; split 0.45 / 0.45 / 0.08 m"
    )
    forearm_length: float = param(
        0.45, unit="m", source="paper §1: 1 m reach; elbow to wrist centre"
    )
    wrist_roll_offset: float = param(
        0.30, unit="m", source=_ASSUMED + "position of the wrist roll joint along the forearm"
    )
    wrist_to_flange: float = param(
        0.08, unit="m", source="paper §1: 1 m reach; wrist centre to flange"
    )
    link_mass: list[float] = param(
        [15.0, 10.0, 6.0, 1.5, 1.0],
        unit="kg",
        size=5,
        source=_ASSUMED + "aluminium links sized for the 6.3 kg micro plus 3 kg force at 1 g (§1)",
    )
    link_radius: list[float] = param(
        [0.10, 0.07, 0.05, 0.04, 0.04],
        unit="m",
        size=5,
        source=_ASSUMED + "radii of the solid cylinders that stand in for the links' mass "
        "distribution (turret about z, upper arm along its length, forearm, wrist, hand)",
    )
    gear_ratio: list[float] = param(
        [250.0, 250.0, 250.0, 100.0, 100.0],
        unit="-",
        size=5,
        source=_ASSUMED + "§1: harmonic drive (50:1) x worm gear (5:1) on joints 1-3, "
        "harmonic drive (100:1) on joints 4-5",
    )
    rotor_inertia: list[float] = param(
        [1.2e-4, 1.2e-4, 1.2e-4, 3.0e-5, 3.0e-5],
        unit="kg*m^2",
        size=5,
        source=_ASSUMED + "servo motor rotor plus harmonic-drive wave generator",
    )
    joint_damping: list[float] = param(
        [8.0, 8.0, 5.0, 0.5, 0.5],
        unit="N*m*s/rad",
        size=5,
        check=NONNEGATIVE,
        source=_ASSUMED + "viscous friction of the gear trains, output side",
    )
    lower_limit: list[float] = param(
        [-2.79, -2.36, -1.40, -2.97, -1.92],
        unit="rad",
        size=5,
        check=FINITE,
        source=_ASSUMED + "PUMA 560-like ranges [3] re-centred on this model's zero pose (upper "
        "arm vertical, forearm horizontal): waist +/-160 deg, shoulder +/-135 deg (PUMA's 270 deg "
        "J2 range), elbow 10 deg short of the straight-arm singularity to 135 deg folded, wrist "
        "roll +/-170 deg, wrist pitch +/-110 deg",
    )
    upper_limit: list[float] = param(
        [2.79, 2.36, 2.36, 2.97, 1.92],
        unit="rad",
        size=5,
        check=FINITE,
        source=_ASSUMED + "PUMA 560-like ranges [3], see lower_limit",
    )
    velocity_limit: list[float] = param(
        [1.25, 1.25, 1.25, 3.1, 3.1],
        unit="rad/s",
        size=5,
        source="derived: motor 3000 rpm (314 rad/s) divided by gear_ratio",
    )
    effort_limit: list[float] = param(
        [300.0, 450.0, 210.0, 65.0, 65.0],
        unit="N*m",
        size=5,
        source="derived: §1 'supports the weight and continuous force exertion capability of "
        "the micro-manipulator throughout the workspace with 1g acceleration', i.e. the static "
        "gravity torque at 2 g of the links, the 6.3 kg micro and 3 kg at the pad, worst case "
        "over the joint range (Pinocchio: 0 / 372 / 172 / 52 / 52 N*m) plus about 20 %; the "
        "waist (no gravity load) gets 1 g of tangential acceleration at 1 m with the arm "
        "stretched (about 30 kg*m^2 with reflected inertia); checked by tests/test_models.py",
    )

    def link_lengths(self) -> list[float]:
        """Length of each link's cylinder, m: the pedestal, the upper arm, the forearm to the
        wrist roll joint and beyond it, and the hand."""
        return [
            self.shoulder_height,
            self.upper_arm_length,
            self.wrist_roll_offset,
            self.forearm_length - self.wrist_roll_offset,
            self.wrist_to_flange,
        ]

    def _validate_extra(self, prefix: str) -> None:
        for k, (lo, hi) in enumerate(zip(self.lower_limit, self.upper_limit, strict=True)):
            if not lo < hi:
                raise ValueError(
                    f"{prefix}lower_limit[{k}] = {lo} rad must be < upper_limit[{k}] = {hi} rad"
                )
        if not self.wrist_roll_offset < self.forearm_length:
            raise ValueError(
                f"{prefix}wrist_roll_offset = {self.wrist_roll_offset} m must be < "
                f"forearm_length = {self.forearm_length} m"
            )
        for k, (mass, radius, length) in enumerate(
            zip(self.link_mass, self.link_radius, self.link_lengths(), strict=True)
        ):
            volume = math.pi * radius**2 * length
            check_density(
                f"{prefix}link_mass[{k}]", mass, volume, f"a cylinder of link_radius[{k}]"
            )


_DEFECT = (
    _ASSUMED + "the plate has no defect unless a scenario injects one (a fault input: contact "
    "lost because the surface is not there): "
)


@dataclasses.dataclass
class WorkpieceHole:
    """A square pocket in the flat plate's top surface (a machined recess, a missing insert),
    centred at surface coordinates (u, v) (u along x_W, v along y_W from the plate's centre),
    2 ``half_width`` wide and ``depth`` deep (a through hole when depth >= the plate's
    thickness). The planner does not know of it: the tool slides over it as if the surface
    were there. ``half_width`` 0 (the default) is no hole."""

    u: float = param(0.0, unit="m", check=FINITE, source=_DEFECT + "centre, along x_W")
    v: float = param(0.0, unit="m", check=FINITE, source=_DEFECT + "centre, along y_W")
    half_width: float = param(
        0.0, unit="m", check=NONNEGATIVE, source=_DEFECT + "half the pocket's side; 0 = no hole"
    )
    depth: float = param(0.005, unit="m", source=_DEFECT + "depth below the top surface")


@dataclasses.dataclass
class WorkpieceStep:
    """A step down in the flat plate's top surface: for u >= ``u`` (u along x_W from the
    plate's centre) the surface lies ``height`` lower (two plates of different thickness butted
    together). The planner does not know of it. ``height`` 0 (the default) is no step."""

    u: float = param(0.0, unit="m", check=FINITE, source=_DEFECT + "where the step is, along x_W")
    height: float = param(
        0.0, unit="m", check=NONNEGATIVE, source=_DEFECT + "drop of the surface; 0 = no step"
    )


@dataclasses.dataclass
class WorkpieceParams:
    """The surfaces the tool works on (with, as fault inputs, a hole or a step in the flat
    plate that the planner does not know of)."""

    kind: str = "flat_plate"
    position: list[float] = param(
        [0.62, 0.0, 0.30],
        unit="m",
        size=3,
        check=FINITE,
        source=_ASSUMED + "centre of the work piece's top surface in W: with the tool down the "
        "wrist centre is then 0.62 m from the shoulder, leaving room in the 0.9 m reach for "
        "the 15 deg incline, the curved surface's tilted tool and the burr edge 0.2 m further",
    )
    friction: float = param(
        0.3,
        unit="-",
        upper=2.0,
        source=_ASSUMED + "Coulomb friction of the work piece surface, as the pad's (Drake "
        "combines the two as 2 mu_1 mu_2 / (mu_1 + mu_2))",
    )
    contact_stiffness: float = param(
        1.0e6,
        unit="N/m",
        source=_ASSUMED + "point-contact stiffness of the metal work piece; 50 times the pad's, "
        "so Drake's series combination k_pad k_wp / (k_pad + k_wp) is within 2 % of the pad",
    )
    contact_dissipation: float = param(
        20.0,
        unit="s/m",
        check=NONNEGATIVE,
        source=_ASSUMED + "Hunt-Crossley dissipation of the work piece surface, as the pad's "
        "(Drake blends the two weighted by the other side's stiffness)",
    )
    incline_deg: float = param(
        15.0,
        unit="deg",
        check=FINITE,
        upper=45.0,
        source=_ASSUMED + "slope of the inclined plate about W's y axis",
    )
    curvature_radius: float = param(
        0.40, unit="m", source=_ASSUMED + "radius of the curved (cylindrical) surface"
    )
    burr_height: float = param(
        0.01, unit="m", source=_ASSUMED + "height of the raised edge on the burr plate"
    )
    burr_width: float = param(
        0.004, unit="m", source=_ASSUMED + "width of the raised edge (a rolled-over burr)"
    )
    plate_size: list[float] = param(
        [0.40, 0.40],
        unit="m",
        size=2,
        source=_ASSUMED + "plate extent along x_W, y_W: several micro workspaces wide",
    )
    plate_thickness: float = param(0.02, unit="m", source=_ASSUMED + "a 2 cm plate")
    home_clearance: float = param(
        0.05,
        unit="m",
        source=_ASSUMED + "gap between the pad's lowest point and the top surface at the home "
        "pose (plant.HOME_Q)",
    )

    hole: WorkpieceHole = dataclasses.field(default_factory=WorkpieceHole)
    step: WorkpieceStep = dataclasses.field(default_factory=WorkpieceStep)

    KINDS = ("flat_plate", "inclined_plate", "curved_surface", "burr_plate")

    def _validate_extra(self, prefix: str) -> None:
        if self.kind not in self.KINDS:
            raise ValueError(f"{prefix}kind = {self.kind!r}: must be one of {self.KINDS}")
        half_x, half_y = self.plate_size[0] / 2.0, self.plate_size[1] / 2.0
        hole, step = self.hole, self.step
        if hole.half_width > 0.0:
            if self.kind != "flat_plate":
                raise ValueError(f"{prefix}hole: only on a flat_plate, got kind {self.kind!r}")
            if abs(hole.u) + hole.half_width >= half_x or abs(hole.v) + hole.half_width >= half_y:
                raise ValueError(
                    f"{prefix}hole: the pocket (u = {hole.u}, v = {hole.v}, half_width = "
                    f"{hole.half_width}) m must lie inside the plate (|u|, |v| + half_width < "
                    f"{half_x}, {half_y} m)"
                )
        if step.height > 0.0:
            if self.kind != "flat_plate":
                raise ValueError(f"{prefix}step: only on a flat_plate, got kind {self.kind!r}")
            if not abs(step.u) < half_x:
                raise ValueError(
                    f"{prefix}step.u = {step.u} m: must lie on the plate, |u| < {half_x}"
                )
            if not step.height < self.plate_thickness:
                raise ValueError(
                    f"{prefix}step.height = {step.height} m: must be < plate_thickness = "
                    f"{self.plate_thickness} m"
                )
            if hole.half_width > 0.0:
                raise ValueError(f"{prefix}step: a hole and a step together are not supported")


@dataclasses.dataclass
class RobotParams:
    """Everything mechanical: the macro, the micro, the tool and the work piece."""

    macro: MacroParams = dataclasses.field(default_factory=MacroParams)
    micro: MicroParams = dataclasses.field(default_factory=MicroParams)
    tool: ToolParams = dataclasses.field(default_factory=ToolParams)
    workpiece: WorkpieceParams = dataclasses.field(default_factory=WorkpieceParams)

    def _validate_extra(self, prefix: str) -> None:
        micro = self.micro
        moving = sum(micro.stage_mass) + sum(micro.arm_mass) + self.tool.spindle_mass
        if not micro.total_mass > moving:
            raise ValueError(
                f"{prefix}micro.total_mass = {micro.total_mass} kg must exceed the moving masses "
                f"(stages + arms + spindle = {moving:.4f} kg): the housing carries the rest"
            )
        tool = self.tool
        check_gyration(
            f"{prefix}tool.spindle_inertia",
            tool.spindle_inertia,
            tool.spindle_mass,
            0.5 * min(micro.envelope[:2]),
            "a spindle inside the micro's cross-section (half its smaller side)",
        )
