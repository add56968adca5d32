"""Recording demonstrations: a task's scripted teacher performs its steps on the training rope.

The teacher stands in for the paper's human operator and uses the trials' arms, IK and grasps.
Every frame of a step records the rope's nodes and the moving arms' poses when they reached
that frame's waypoint. The record is `records.Demonstration` (plain data).
"""

from __future__ import annotations

import json
from dataclasses import asdict, is_dataclass
from pathlib import Path

from tsmrpm_bench.engines import Scene, open_scene
from tsmrpm_bench.records import Demonstration, DemonstrationError, DemoStep
from tsmrpm_bench.run_folder import demonstration_file
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.execute import Run
from tsmrpm_bench.tasks import TASKS, Task


def record(task: str | Task, frames: int, scene: Scene) -> Demonstration:
    """Perform the task's teacher (a task or a registered one's name) on its training rope in
    `scene`, step by step; RuntimeError if a step fails, severs the rope or misses a
    waypoint."""
    config = scene.config
    task = TASKS.get(task) if isinstance(task, str) else task
    task_name = task.name
    state = task.training_state
    nodes = state.nodes(config.rope.length_m, config.rope.segments)
    steps = task.teacher(frames, config)
    run = Run.start(scene, nodes, state.root_pose, task.fixtures(nodes, config))
    recorded = []
    for index, step in enumerate(steps):
        ended = run.perform(step)
        execution = ended or run.result()
        done = execution.step_records[index] if len(execution.step_records) > index else None
        if ended is not None or done is None or len(done.nodes) != step.frames:
            frames_done = 0 if done is None else len(done.nodes)
            raise RuntimeError(
                f"The {task_name} demonstration failed in step {index}: status "
                f"{execution.status}, severed {execution.severed}, {frames_done} of "
                f"{step.frames} frames. {execution.error}"
            )
        held = run.held_nodes()
        grasp_index = held.get(step.motions[0].arm, -1) if step.motions else -1
        recorded.append(
            DemoStep(
                step,
                grasp_index,
                done.nodes,
                done.tcp_positions,
                done.tcp_rotations,
                done.final_nodes,
            )
        )
    return Demonstration(task=task_name, steps=tuple(recorded))


def load_or_record(folder: Path, task: str | Task, frames: int, config: SimConfig) -> Demonstration:
    """The demonstration saved in `folder` (OUT/demos) if it was recorded with these settings
    (the task's, a task or a registered one's name); recorded and saved otherwise. A saved
    one with other settings is an error."""
    owner = TASKS.get(task) if isinstance(task, str) else task
    path = demonstration_file(folder, owner.name)
    task_settings = asdict(owner) if is_dataclass(owner) else repr(owner)
    settings = {"task": owner.name, "task_settings": task_settings, "frames": frames}
    settings["simulation"] = asdict(config)
    settings = json.loads(json.dumps(settings))
    if path.exists():
        demo, saved = Demonstration.load(path)
        if saved != settings:
            raise DemonstrationError(
                f"{path} was recorded with other settings than this run's; use another "
                "output folder or delete it."
            )
        return demo
    with open_scene(config) as scene:
        demo = record(owner, frames, scene)
    demo.save(path, settings)
    return demo
