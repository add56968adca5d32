"""Settings of the simulated scene: physics, rope, layout of the arms, grasping and motion.

Plain records (NumPy only): the harness's configs and reports read them without PyBullet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tsmrpm._validation import check_config_fields, check_field_ranges

OVERSTRETCH_ROUNDING_M = 1e-9
# The most segments a rope may have; an engine may keep fewer right (`Engine.max_segments`).
MAX_SEGMENTS = 200
# PyBullet (3.2.7) keeps a multibody's state in buffers of 128 position values: 7 for the base
# and 4 for each spherical joint, so 31 segments fill 127. Measured beyond that: from 32
# segments the base's velocity reads 1 m/s at rest, and from 34 placing the rope turns its
# state into NaN.
PYBULLET_MAX_SEGMENTS = 31


@dataclass(frozen=True)
class RopeConfig:
    """Physical settings of the rope (SI units).

    Attributes
    ----------
    segments : int
        Number of rigid segments (the paper: 20).
    segment_length_m : float
        Length of each segment (the paper: 2 cm).
    radius_m : float
        Radius of the segments' cylinders.
    segment_mass_kg : float
        Mass of each segment (about 1.4 g: a 5 mm radius cord of density ~1100 kg/m^3).
    joint_damping : float
        PyBullet joint damping of every spherical joint. It acts on gram-scale segments of
        ~5e-8 kg m^2: values near 0.5 make the explicit damping unstable and the rope explodes.
    bending_friction_nm : float
        Maximum torque of the velocity motor on every joint (bending resistance); 0, the
        default, turns the motors off.
    lateral_friction : float
        Coulomb friction coefficient against the table.
    rolling_friction, spinning_friction : float
        Without them the segments roll about their own axes (the spherical joints allow the
        twist) and a rope left on the table creeps by centimetres; 1e-3 holds it within 0.1 mm.
    linear_damping, angular_damping : float
        PyBullet's velocity damping of each segment (its defaults).
    inertia_scale : float
        Each segment gets the isotropic rotational inertia m (3 r^2 + L^2) / 12 times this.
        A solid 2 cm x 5 mm cylinder of 1.4 g has about 2e-8 kg m^2 about its axis, and the
        twist of such links on spherical joints makes the grasped chain diverge within a
        tenth of a second when dragged at 0.1 m/s; 100 keeps it stable up to being pulled taut.
        The rope moves quasi-statically on the table, where rotational inertia barely matters.
    shape : str
        "cylinder" (the paper's) or "capsule".
    self_collision : bool
        Whether segments that are not neighbours collide with each other (off for the paper's
        rope, which lies flat and never meets itself; a knot needs it).
    """

    segments: int = 20
    segment_length_m: float = 0.02
    radius_m: float = 0.005
    segment_mass_kg: float = 0.0014
    joint_damping: float = 1e-4
    bending_friction_nm: float = 0.0
    lateral_friction: float = 0.5
    rolling_friction: float = 1e-3
    spinning_friction: float = 1e-3
    linear_damping: float = 0.04
    angular_damping: float = 0.04
    inertia_scale: float = 100.0
    shape: str = "cylinder"
    self_collision: bool = False

    def __post_init__(self):
        check_config_fields(
            self,
            positive=("segment_length_m", "radius_m", "segment_mass_kg", "inertia_scale"),
            non_negative=(
                "joint_damping",
                "bending_friction_nm",
                "lateral_friction",
                "rolling_friction",
                "spinning_friction",
                "linear_damping",
                "angular_damping",
            ),
            integers={"segments": (2, MAX_SEGMENTS)},
        )
        # The rope lies on the table's 1 m x 1 m workspace (assets/table).
        check_field_ranges(self, {"segment_length_m": (1e-3, 1.0 / self.segments)})
        if not isinstance(self.self_collision, bool):
            raise ValueError(
                f"RopeConfig.self_collision must be true or false, got {self.self_collision!r}."
            )
        if self.shape not in ("cylinder", "capsule"):
            raise ValueError(
                f"RopeConfig.shape must be 'cylinder' or 'capsule', got {self.shape!r}."
            )

    @property
    def length_m(self) -> float:
        """Total rope length."""
        return self.segments * self.segment_length_m

    def is_overstretched(self, gripper_distance_m: float) -> bool:
        """The paper's criterion (Section V): grippers farther apart than the rope is long, by
        more than rounding (a straight rope's end lies its length from the root, give or take
        1e-16 m: that is no overstretch)."""
        return bool(gripper_distance_m > self.length_m + OVERSTRETCH_ROUNDING_M)


@dataclass(frozen=True)
class SimConfig:
    """Everything a trial's physics depends on (SI units, angles in radians).

    Attributes
    ----------
    engine : str
        The physics engine that simulates the scene (`tsmrpm_bench.engines`).
    time_step_s : float
        Physics and control tick.
    solver_iterations : int
        Bullet's constraint solver iterations per step.
    solver_residual_threshold : float
        Bullet's early exit of the solver (the default 1e-7 costs twice the time).
    rope : RopeConfig
        The rope.
    root_arm_base : (x, y, yaw)
        Base of the arm holding the root, in the frame of the trial's root pose (origin at P0,
        x along theta0): the arms stand on a fixture that is placed with the rope's root.
    free_arm_base : (x, y, yaw)
        Base of the arm moving the grasp point, in the same frame.
    grasp_max_force_n : float
        Force limit of each grasp constraint.
    tensile_limit_n : float
        The free grasp lets go (the rope severs) when its constraint force exceeds this.
    sever_tolerance_m : float
        The rope severs when the grippers are farther apart than its length plus this.
    max_tcp_speed_m_s : float
        Cartesian speed of the moving gripper between waypoints.
    ik_tolerance_m : float
        A waypoint whose IK solution misses it by more than this is unreachable.
    settle_s : float
        Simulated time for the rope to settle after grasping and after the last waypoint.
    max_speed_m_s : float
        A segment faster than this means the simulation has blown up.
    """

    engine: str = "pybullet"
    time_step_s: float = 1.0 / 120.0
    solver_iterations: int = 10
    solver_residual_threshold: float = 1e-4
    rope: RopeConfig = field(default_factory=RopeConfig)
    root_arm_base: tuple[float, float, float] = (-0.45, -0.10, 0.0)
    free_arm_base: tuple[float, float, float] = (0.0, 0.60, -1.5707963267948966)
    grasp_max_force_n: float = 20.0
    tensile_limit_n: float = 10.0
    sever_tolerance_m: float = 0.005
    max_tcp_speed_m_s: float = 0.30
    ik_tolerance_m: float = 1e-3
    settle_s: float = 0.10
    max_speed_m_s: float = 20.0

    def __post_init__(self):
        check_config_fields(
            self,
            positive=(
                "time_step_s",
                "solver_residual_threshold",
                "grasp_max_force_n",
                "tensile_limit_n",
                "max_tcp_speed_m_s",
                "ik_tolerance_m",
                "max_speed_m_s",
            ),
            non_negative=("sever_tolerance_m", "settle_s"),
            integers={"solver_iterations": (1, 1000)},
        )
        # Bounds on the steps a trial takes (a few simulated seconds at 120 Hz): at most
        # 10 kHz, settles of at most 10 s, the gripper at least 1 cm/s.
        check_field_ranges(
            self,
            {
                "time_step_s": (1e-4, 0.05),
                "settle_s": (0.0, 10.0),
                "max_tcp_speed_m_s": (0.01, 10.0),
            },
        )
