"""Grasp proposals, part indexing of candidates and task-conditioned selection (SPEC module C).

``make_proposer(name, cfg)`` gives a proposer (``antipodal`` built in, ``anygrasp`` the SDK adapter);
``PartIndex(points, instance_ids, part_of_instance).assign(grasps)`` labels candidates with the part between the
fingers; ``select_grasp`` / ``plan_grasp`` keep candidates on the task's parts and take the best feasible one.
Frame conventions: ``roboseg.grasping.grasp``.
"""

from roboseg.grasping.assignment import PartIndex, coverage
from roboseg.grasping.config import GraspConfig, GripperGeometry
from roboseg.grasping.grasp import Grasp, grasp_from_tcp, grasp_to_tcp
from roboseg.grasping.proposer import GraspProposer, make_proposer, proposer_names
from roboseg.grasping.selection import (GraspFailure, GraspPlan, SelectionResult, plan_grasp, select_grasp,
                                        target_candidates)

__all__ = ["Grasp", "GraspConfig", "GraspFailure", "GraspPlan", "GraspProposer", "GripperGeometry", "PartIndex",
           "SelectionResult", "coverage", "grasp_from_tcp", "grasp_to_tcp", "make_proposer", "plan_grasp",
           "proposer_names", "select_grasp", "target_candidates"]
