"""Transfer methods: each one object behind a small protocol, registered by name.

A method is a frozen dataclass: its fields are its parameters, which a config's
``[methods.NAME]`` table sets (or sweeps), and its `label` names it in tables. A method that
has a field `rpm` (a `tsmrpm.RPMConfig`) gets the config's ``[registration]``
settings there; no other method is given them. Before each step of a trial the method
declares the registration it plans from (a `RegistrationRequest`, or None if it
registers on its own) and turns the demonstration's step and the latest observation into a
`records.Plan`; with `observes_once` it plans every step on the first observation.
Methods whose requests are equal share one registration per trial: the request is the key,
so two methods share only what really is the same registration. A method's
`registration_s` is that registration's time plus its own planning, i.e. what the method
alone would have cost.

Adding a method is one file that calls `register_method` (see `plugins`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np
from tsmrpm_bench.plugins import Registry, hook
from tsmrpm_bench.records import Demonstration, DemoStep, Observation, Plan, PlannedGrasp
from tsmrpm_bench.sim.records import Motion, root_frame

from tsmrpm import Registration, RPMConfig, TSMTransfer, tps_rpm, tsm_transfer
from tsmrpm.transfer import warp_poses


@dataclass(frozen=True)
class RegistrationRequest:
    """TPS-RPM of a demonstration step's first frame onto the observed points, in the
    observation's dimensions (the table's plane, or space).

    Equal requests are one registration: methods declaring the same request share it.
    """

    config: RPMConfig
    fixed_pairs: tuple[tuple[int, int], ...] = ()

    def register(self, step: DemoStep, observation: Observation) -> Registration:
        return tps_rpm(
            step.nodes[0, :, : observation.dim],
            observation.points,
            self.config,
            fixed_pairs=list(self.fixed_pairs) or None,
        )


# What a method's request registers: a tsmrpm.Registration for the RPM methods.
RegistrationT = TypeVar("RegistrationT")
RegistrationT_co = TypeVar("RegistrationT_co", covariant=True)


class Request(Protocol[RegistrationT_co]):
    """A shared registration: a frozen (hashable) object; equal requests are one registration."""

    def register(self, step: DemoStep, observation: Observation) -> RegistrationT_co:
        """Register the demonstration's `step` onto `observation`."""


@runtime_checkable
class Method(Protocol[RegistrationT]):
    """The protocol of a transfer method; `RegistrationT` is what its request registers."""

    @property
    def name(self) -> str: ...

    @property
    def label(self) -> str: ...

    def registration(self) -> Request[RegistrationT] | None:
        """The shared registration this method plans from (any frozen object with
        ``register(step, observation)``, a `Request`), or None."""

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: RegistrationT | None,
    ) -> Plan:
        """The plan of the demonstration's `step` for `observation`; `registration` is the
        result of the request for that step."""

    @property
    def observes_once(self) -> bool:
        """Whether it plans every step from the first observation (else from the rope as it
        lies before each step)."""

    def registration_for(self, observation: Observation) -> Request[RegistrationT] | None:
        """The registration it plans `observation` from: where that depends on what was seen
        (a rope traced in a cloud), else its `registration()`."""

    @property
    def plans_on_traced_rope(self) -> bool:
        """Whether it plans from the rope traced in a cloud (else from the cloud itself)."""

    @property
    def registers_twice_on_noise(self) -> bool:
        """Whether it registers a second time where noise or dropped points make the observed
        curve differ from the rope of known length (the report says its time holds both)."""


class MethodDefaults:
    """The defaults of a method's hooks: it plans each step from the rope as it lies then,
    from its one `registration()`, on the observed points."""

    observes_once: bool = False
    plans_on_traced_rope: ClassVar[bool] = False

    @property
    def registers_twice_on_noise(self) -> bool:
        return False

    def registration_for(self, observation: Observation) -> Any:
        return self.registration()  # type: ignore[attr-defined]


# What a method must have; the other hooks of `Method` have `MethodDefaults`' defaults.
REQUIRED_HOOKS = ("name", "label", "registration", "plan", "observes_once")
# Declared in version 0.7: a method without them runs on `MethodDefaults`' with a warning.
DECLARED_HOOKS = (
    "registration_for", "plans_on_traced_rope", "registers_twice_on_noise"
)  # fmt: skip

METHODS: Registry[Method[Any]] = Registry("method")
MethodT = TypeVar("MethodT", bound=Method[Any])
RequestT = TypeVar("RequestT")


def register_method(method: MethodT) -> MethodT:
    """Make `method` available by its name (to configs, `show` and the report)."""
    old_form = _protocol_of_0_2(method)
    missing = [name for name in REQUIRED_HOOKS if not hasattr(method, name)]
    if old_form or missing:
        lacking = f", which lacks {', '.join(f'`{name}`' for name in missing)}" if missing else ""
        raise TypeError(
            "Expected a method with `name`, `label`, `registration()`, `plan(demonstration, "
            "step, observation, registration)` returning a Plan and `observes_once` (subclass "
            f"tsmrpm_bench.methods.MethodDefaults for its default), got {type(method)!r}"
            + (f", which {old_form}" if old_form else lacking)
            + "."
        )
    for name in DECLARED_HOOKS:  # a method of 0.6 without them: a DeprecationWarning, once
        hook(method, name, MethodDefaults)
    METHODS.register(method)
    return method


def _protocol_of_0_2(method: object) -> str:
    """What marks `method` as written for version 0.2's protocol (`registration(config)`,
    `plan(demonstration, observation, registration, config)`), or ''."""
    import inspect

    def parameters(name: str) -> list[str] | None:
        function = getattr(method, name, None)
        if not callable(function):
            return None
        try:
            return list(inspect.signature(function).parameters)
        except (TypeError, ValueError):
            return None

    registration, plan = parameters("registration"), parameters("plan")
    if registration and len(registration) == 1 and plan and plan[-1:] == ["config"]:
        return (
            "has version 0.2's `registration(config)` and `plan(..., config)`: CHANGELOG.md's "
            "0.3.0 Migration shows the new form"
        )
    return ""


@dataclass(frozen=True)
class PlannedMethod:
    """One method's outcome of planning a step: a plan and its cost, or the error that
    stopped it."""

    plan: Plan | None
    registration_s: float
    error: Exception | None = None


def make_plans(
    methods: tuple[Method[Any], ...],
    demonstration: Demonstration,
    step: int,
    observation: Observation,
) -> dict[str, PlannedMethod]:
    """Plan `step` with every method; a method that fails gets its error, and the others
    still plan. Methods with equal requests share one registration."""
    shared: dict[Request[Any], tuple[Any, float, Exception | None]] = {}
    planned = {}
    for method in methods:
        name = method.name
        try:
            request = requested(method, observation)
        except Exception as error:  # noqa: BLE001 - the method fails, the trial goes on
            planned[name] = PlannedMethod(None, float("nan"), error)
            continue
        registration, seconds, failure = None, 0.0, None
        if request is not None and not releases_only(demonstration.steps[step]):
            if request not in shared:
                started = time.perf_counter()
                try:
                    result = request.register(demonstration.steps[step], observation)
                    shared[request] = (result, time.perf_counter() - started, None)
                except Exception as error:  # noqa: BLE001 - every method sharing it fails
                    shared[request] = (None, time.perf_counter() - started, error)
            registration, seconds, failure = shared[request]
        if failure is not None:
            planned[name] = PlannedMethod(None, seconds, failure)
            continue
        started = time.perf_counter()
        try:
            plan = method.plan(demonstration, step, observation, registration)
            planned[name] = PlannedMethod(plan, seconds + time.perf_counter() - started)
        except Exception as error:  # noqa: BLE001 - the method fails, the trial goes on
            planned[name] = PlannedMethod(None, seconds + time.perf_counter() - started, error)
    return planned


def requested(method: Method[Any], observation: Observation) -> Request[Any] | None:
    """The registration `method` plans `observation` from (its `registration_for`)."""
    return hook(method, "registration_for", MethodDefaults)(observation)


def unless_traced(request: RequestT | None, observation: Observation) -> RequestT | None:
    """`request`, unless `observation` holds a rope traced in a cloud: a tangent mapping
    then registers onto that rope itself, and shares nothing."""
    return None if observation.rope is not None else request


def traced(observation: Observation) -> np.ndarray:
    """The observed rope as an ordered curve, root first: the rope traced in a cloud, or the
    points where they are the rope's nodes in order; ValueError for a cloud whose rope could
    not be traced."""
    if observation.rope is not None:
        return observation.rope
    if not observation.ordered:
        raise ValueError("Expected a rope traced in the observed cloud; tracing failed there.")
    return observation.points


def method_label(method: str) -> str:
    """The label of the registered method `method` (its name where none is registered)."""
    if method not in METHODS.names():  # names() loads the built-ins and entry points first
        return method
    return getattr(METHODS.get(method), "label", method)


def _root_pairs(anchored: bool) -> tuple[tuple[int, int], ...]:
    return ((0, 0),) if anchored else ()


def _yaws(rotations: np.ndarray) -> np.ndarray:
    return np.unwrap(np.arctan2(rotations[:, 1, 0], rotations[:, 0, 0]))


def releases_only(step: DemoStep) -> bool:
    """Whether the demonstration's `step` only lets go (no grasp, no motion): there is nothing
    to transfer, so no method registers for it and each plans its releases."""
    return not step.step.grasps and not step.step.motions


def held_nodes(demonstration: Demonstration, step: int) -> dict[str, int]:
    """The node each arm holds while the demonstration's `step` moves (after its releases and
    grasps), by arm: what the teacher's grasps of that step and the earlier ones leave."""
    holding: dict[str, int] = {}
    for demo_step in demonstration.steps[: step + 1]:
        for arm in demo_step.step.releases:
            holding.pop(arm, None)
        for grasp in demo_step.step.grasps:
            holding[grasp.arm] = grasp.node
    return holding


def clamped_node(demonstration: Demonstration, step: int) -> int:
    """The node a rigid grasp holds while the demonstration's `step` moves (a clamp pins the
    rope's position and direction there), the root's where none does."""
    rigid: dict[str, int] = {}
    for demo_step in demonstration.steps[: step + 1]:
        for arm in demo_step.step.releases:
            rigid.pop(arm, None)
        for grasp in demo_step.step.grasps:
            rigid.pop(grasp.arm, None)
            if grasp.rigid:
                rigid[grasp.arm] = grasp.node
    return min(rigid.values(), default=0)


@dataclass(frozen=True)
class ArmPath:
    """One moving arm's transferred path: the node it grasps in the step (an index of the
    observed points or of the rope, `on`; unused where it grasps nothing), its waypoints
    (T, 3) and its yaws (T,)."""

    grasp_index: int
    waypoints: np.ndarray
    yaws: np.ndarray
    on: str = "points"


def arms_plan(step: DemoStep, observation: Observation, paths: dict[str, ArmPath]) -> Plan:
    """The plan of a step whose every moving arm is transferred (`paths`, by arm): each
    moving arm makes its transferred grasp, if the teacher grasped with it in this step, and
    follows its path; a grasp by an arm that does not move must be on the root (observed
    point 0, at the root pose's yaw), as in `step_plan`. A step that only lets go plans its
    releases."""
    grasps = []
    for grasp in step.step.grasps:
        path = paths.get(grasp.arm)
        if path is not None:
            yaw = float(path.yaws[0])
            grasps.append(PlannedGrasp(grasp.arm, path.grasp_index, yaw, grasp.rigid, path.on))
        elif grasp.node == 0:
            root_yaw = observation.root_pose[2]
            grasps.append(PlannedGrasp(grasp.arm, 0, root_yaw, grasp.rigid, "points"))
        else:
            raise ValueError(
                f"Expected the demonstration's grasps by arms that do not move on the root, got "
                f"node {grasp.node} by the {grasp.arm} arm."
            )
    motions = tuple(
        Motion(motion.arm, paths[motion.arm].waypoints, paths[motion.arm].yaws)
        for motion in step.step.motions
    )
    return Plan(tuple(grasps), motions, step.step.releases)


def step_plan(
    step: DemoStep,
    observation: Observation,
    grasp_index: int,
    waypoints: np.ndarray,
    yaws: np.ndarray,
    on: str = "points",
) -> Plan:
    """The plan of a transferred step: the step's moving arm grasps `grasp_index` (of the
    observed points or of the rope, `on`) and follows `waypoints` (T, 3) at `yaws`; its other
    grasps are on the root, where the root gripper holds it (observed point 0), and its
    releases are the demonstration's."""
    arm = step.moving_arm
    grasps = []
    for grasp in step.step.grasps:
        if grasp.arm == arm:
            grasps.append(PlannedGrasp(arm, grasp_index, float(yaws[0]), grasp.rigid, on))
        elif grasp.node == 0:
            root_yaw = observation.root_pose[2]
            grasps.append(PlannedGrasp(grasp.arm, 0, root_yaw, grasp.rigid, "points"))
        else:
            raise ValueError(
                f"Expected the demonstration's other grasps on the root, got node {grasp.node} "
                f"by the {grasp.arm} arm: this method transfers one moving arm's grasp."
            )
    return Plan(tuple(grasps), (Motion(arm, waypoints, yaws),), step.step.releases)


def warped_plan(
    step: DemoStep, observation: Observation, positions: np.ndarray, rotations: np.ndarray
) -> Plan:
    """The plan of a warped gripper trajectory (Eq. 8-9, by any registration): its waypoints
    and yaws; the grasp is the observed point nearest the first warped waypoint."""
    first = positions[0, : observation.dim]
    grasp = int(np.argmin(np.linalg.norm(observation.points - first, axis=1)))
    return step_plan(step, observation, grasp, positions, _yaws(rotations))


def warped_arms_plan(step: DemoStep, observation: Observation, registration: Registration) -> Plan:
    """The plan of a step with several moving arms, each arm's gripper poses warped by the
    step's one registration (Eq. 8-9); an arm that grasps takes the observed point nearest
    its first warped waypoint."""
    paths = {}
    for arm_index, motion in enumerate(step.step.motions):
        warped = warp_poses(
            registration, step.tcp_positions[arm_index], step.tcp_rotations[arm_index]
        )
        assert warped.rotations is not None  # rotations in, rotations out
        first = warped.positions[0, : observation.dim]
        grasp = int(np.argmin(np.linalg.norm(observation.points - first, axis=1)))
        paths[motion.arm] = ArmPath(grasp, warped.positions, _yaws(warped.rotations))
    return arms_plan(step, observation, paths)


def tangent_plan(step: DemoStep, observation: Observation, transfer: TSMTransfer, on: str) -> Plan:
    """The plan of a tangent space mapping (Eq. 11-13, by any registration): its path (a
    planar one at the demonstration's heights), its grasp of Eq. (11) on the points or the
    rope."""
    waypoints = transfer.positions
    if waypoints.shape[1] == 2:
        waypoints = np.hstack([waypoints, step.tcp_positions[0][:, 2:]])
    return step_plan(
        step, observation, transfer.grasp_index, waypoints, _yaws(transfer.rotations), on
    )


@dataclass(frozen=True)
class TpsRpm(MethodDefaults):
    """TPS-RPM trajectory transfer (Eq. 8-9): the gripper poses warped by the registration;
    the grasp is the observed point nearest the first warped waypoint."""

    name: str = "tps-rpm"
    label: str = "TPS-RPM"
    anchored: bool = False  # the roots are known to correspond: fixed_pairs=[(0, 0)]
    observes_once: bool = False  # plan every step from the first observation
    rpm: RPMConfig = RPMConfig()

    def registration(self) -> RegistrationRequest:
        return RegistrationRequest(self.rpm, _root_pairs(self.anchored))

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: Registration | None,
    ) -> Plan:
        demo_step = demonstration.steps[step]
        if releases_only(demo_step):
            return arms_plan(demo_step, observation, {})
        assert registration is not None  # `registration` always requests one
        if len(demo_step.step.motions) > 1:
            return warped_arms_plan(demo_step, observation, registration)
        warped = warp_poses(registration, demo_step.tcp_positions[0], demo_step.tcp_rotations[0])
        assert warped.rotations is not None  # rotations in, rotations out
        return warped_plan(demo_step, observation, warped.positions, warped.rotations)


@dataclass(frozen=True)
class TsmRpm(MethodDefaults):
    """TSM-RPM trajectory transfer (Eq. 10-13): training tangents mapped onto the observed
    rope, the grasp by Eq. (11), the path integrated along the rope (Eq. 12).

    With `known_length` (the default) the observed curve is taken as the rope of known
    length: resampled at equal arc lengths to the rope's nodes where noise or dropped points
    make it differ, so every plan keeps the rope's length (Theorem 1 with a known length,
    `tsmrpm.tsm_transfer`) and grasps a rope node; on exact observations this is the
    paper's method bit for bit. Without it, the paper's method: the observed polyline's
    length is kept, and noise lengthens it.
    """

    name: str = "tsm-rpm"
    label: str = "TSM-RPM"
    anchored: bool = False
    observes_once: bool = False  # plan every step from the first observation
    variant: str = "cartesian"  # "cartesian" (Eq. 13, shares TPS-RPM's registration) or "tangent"
    known_length: bool = True
    rpm: RPMConfig = RPMConfig()
    plans_on_traced_rope: ClassVar[bool] = True

    @property
    def registers_twice_on_noise(self) -> bool:
        return self.known_length and self.registration() is not None

    def __post_init__(self):
        if self.variant not in ("cartesian", "tangent"):
            raise ValueError(f"Expected `variant` 'cartesian' or 'tangent', got {self.variant!r}.")

    def registration(self) -> RegistrationRequest | None:
        if self.variant != "cartesian":
            return None  # the tangent variant registers the tangent graphs itself
        return RegistrationRequest(self.rpm, _root_pairs(self.anchored))

    def registration_for(self, observation: Observation) -> RegistrationRequest | None:
        return unless_traced(self.registration(), observation)

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: Registration | None,
    ) -> Plan:
        demo_step = demonstration.steps[step]
        if releases_only(demo_step):
            return arms_plan(demo_step, observation, {})
        if len(demo_step.step.motions) > 1:
            return self._plan_arms(demonstration, step, observation, registration)
        # The tangent graphs share the arc-length axis: one rotation start (Eq. 10).
        tangent = self.variant != "cartesian"
        transfer = tsm_transfer(
            demo_step.nodes[:, :, : observation.dim],
            traced(observation),
            demo_step.grasp_index,
            config=replace(self.rpm, rotation_starts=1) if tangent else self.rpm,
            variant=self.variant,
            fixed_pairs=list(_root_pairs(self.anchored)) or None,
            registration=registration,
            rope_length=observation.rope_length_m if self.known_length else None,
        )
        on_rope = self.known_length or observation.rope is not None
        return tangent_plan(demo_step, observation, transfer, "rope" if on_rope else "points")

    def _plan_arms(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: Registration | None,
    ) -> Plan:
        """Two moving arms: each gripper follows the node it holds on the predicted rope of
        every frame (Eq. 12), integrated from the clamped node (`clamped_node`: where a rigid
        grasp pins the rope's position and direction; the root where none does), which is
        carried as the demonstration's moved (turned as the tangents are, `alignment`). The
        gripper keeps the demonstration's offset of its TCP from its node, turned likewise;
        its yaw is the demonstration's turned by the alignment. Both held nodes lie on one
        predicted rope of the rope's length, so the grippers are never planned farther apart
        than the rope between them (Theorem 1), but for the demonstration's own offsets."""
        demo_step = demonstration.steps[step]
        dim = observation.dim
        holding = held_nodes(demonstration, step)
        tangent = self.variant != "cartesian"
        on = "rope" if self.known_length or observation.rope is not None else "points"
        train = demo_step.nodes[:, :, :dim]
        transfers: dict[int, TSMTransfer] = {}

        def transfer_of(node: int) -> TSMTransfer:
            if node not in transfers:
                transfers[node] = tsm_transfer(
                    train,
                    traced(observation),
                    node,
                    config=replace(self.rpm, rotation_starts=1) if tangent else self.rpm,
                    variant=self.variant,
                    fixed_pairs=list(_root_pairs(self.anchored)) or None,
                    registration=registration,
                    rope_length=observation.rope_length_m if self.known_length else None,
                )
            return transfers[node]

        anchor = clamped_node(demonstration, step)
        pinned = transfer_of(anchor)
        shapes, turn = pinned.shapes, pinned.alignment
        # The clamped node's test position at every frame: where it lies, moved as the
        # demonstration's did.
        carried = shapes[0, pinned.grasp_index] + (train[:, anchor] - train[0, anchor]) @ turn.T
        paths = {}
        for arm_index, motion in enumerate(demo_step.step.motions):
            node = holding.get(motion.arm)
            if node is None:
                raise ValueError(
                    f"Expected the {motion.arm} arm to hold the rope while it moves: TSM-RPM "
                    "transfers a gripper by the node it holds."
                )
            transfer = transfer_of(node)
            along = shapes[:, transfer.grasp_index] - shapes[:, pinned.grasp_index]
            offset = (demo_step.tcp_positions[arm_index][:, :dim] - train[:, node]) @ turn.T
            waypoints = carried + along + offset
            if dim == 2:
                waypoints = np.hstack([waypoints, demo_step.tcp_positions[arm_index][:, 2:]])
            yaws = _yaws(demo_step.tcp_rotations[arm_index]) + np.arctan2(turn[1, 0], turn[0, 0])
            paths[motion.arm] = ArmPath(transfer.grasp_index, waypoints, yaws, on)
        return arms_plan(demo_step, observation, paths)


@dataclass(frozen=True)
class Scripted(MethodDefaults):
    """The teacher's script without transfer: each step's recorded waypoints carried rigidly
    into the test rope's root frame, grasping the node the teacher grasped. What the
    demonstration does on a test rope that no registration adapts it to: the ceiling's
    baseline."""

    name: str = "scripted"
    label: str = "Teacher's script"

    def registration(self) -> None:
        return None

    def plan(
        self,
        demonstration: Demonstration,
        step: int,
        observation: Observation,
        registration: None,
    ) -> Plan:
        demo_step = demonstration.steps[step]
        origin, rotation = root_frame(observation.root_pose)
        if len(demo_step.step.motions) != 1:  # none (releases only), or two arms
            holding = held_nodes(demonstration, step)
            paths = {}
            for motion in demo_step.step.motions:
                carried = np.array(motion.waypoints, dtype=float)
                carried[:, :2] = carried[:, :2] @ rotation.T + origin
                turned = np.asarray(motion.yaws) + observation.root_pose[2]
                node = holding.get(motion.arm, -1)
                paths[motion.arm] = ArmPath(node, carried, turned, "rope")
            return arms_plan(demo_step, observation, paths)
        waypoints = np.array(demo_step.step.motions[0].waypoints, dtype=float)
        waypoints[:, :2] = waypoints[:, :2] @ rotation.T + origin
        yaws = np.asarray(demo_step.step.motions[0].yaws) + observation.root_pose[2]
        return step_plan(demo_step, observation, demo_step.grasp_index, waypoints, yaws, "rope")


for _method in (
    Scripted(),
    TpsRpm(),
    TsmRpm(),
    TsmRpm("tsm-rpm-paper", "TSM-RPM (observed length)", known_length=False),
    TpsRpm("tps-rpm-anchored", "TPS-RPM (root anchored)", anchored=True),
    TsmRpm("tsm-rpm-anchored", "TSM-RPM (root anchored)", anchored=True),
    TsmRpm("tsm-rpm-tangent", "TSM-RPM (Eq. 10)", variant="tangent"),
    TsmRpm("tsm-rpm-once", "TSM-RPM (first observation)", observes_once=True),
    TpsRpm("tps-rpm-once", "TPS-RPM (first observation)", observes_once=True),
):
    register_method(_method)
