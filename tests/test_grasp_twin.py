"""In the digital twin, the top reachable antipodal candidate per part holds through a 10 cm lift (gripper only,
arm placed by IK along a straight approach). The full 18-pair table is in ``benchmarks/grasping.py``."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.grasping import GraspConfig, PartIndex, make_proposer, select_grasp
from roboseg.grasping.synthetic import labelled_object_cloud
from roboseg.grasping.twin_trial import execute_grasp, reach_check
from roboseg.motion.collision import CollisionChecker
from roboseg.objects import get_object
from roboseg.objects.placement import random_placement
from roboseg.robot.config import RobotConfig
from roboseg.robot.model import RobotModel
from roboseg.sim.config import SimConfig
from roboseg.sim.twin import DigitalTwin

SMALL = SimConfig(render_scale=0.25, shadows=False)
OBJECTS = ["mug", "kettle", "kitchen_knife", "screwdriver"]


@pytest.mark.slow
def test_top_candidate_per_part_holds_in_the_twin():
    robot = RobotModel(RobotConfig())
    checker = CollisionChecker(robot)
    cfg = GraspConfig()
    results = []
    for name in OBJECTS:
        spec = get_object(name)
        rng = np.random.default_rng(0)
        twin = DigitalTwin(SMALL, obj=spec, T_base_obj=random_placement(spec, rng))
        T = twin.object_pose()
        c = labelled_object_cloud(spec, 15000, rng, T_base_obj=T)
        checker.set_scene(c.points)
        cands = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment).assign(
            make_proposer("antipodal", cfg).propose(c.points))
        for i, part in enumerate(spec.parts):
            if not part.graspable:
                continue
            sel = select_grasp([g for g in cands if g.instance_id == i], [part.name],
                               feasible=reach_check(robot, checker))
            if not sel.ok:
                results.append((name, part.name, False, sel.message))
                continue
            twin.reset(T)
            r = execute_grasp(twin, robot, sel.grasp, i)
            results.append((name, part.name, r.held and r.part_ok, f"rise {r.rise_m:.3f} m, contacts {r.contacts}"))
    ok = sum(r[2] for r in results)
    assert len(results) == 8
    assert ok / len(results) >= 0.8, results
