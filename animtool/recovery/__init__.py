"""Footstep recovery from the capture point.

* :mod:`~animtool.recovery.body`: :class:`StepBody`, what the layer reads of a rig (LIPM
  height, soles, leg capsules, reach, stance width).
* :mod:`~animtool.recovery.capturability`: the LIPM capture point (DCM) and N-step
  capturability (Koolen et al. 2012).
* :mod:`~animtool.recovery.footsteps`: :class:`FootstepPlanner`, called at the switch from
  planted balance (:meth:`~FootstepPlanner.plan_at_switch`) and at every touchdown
  (:meth:`~FootstepPlanner.plan_at_touchdown`); each returns a :class:`RecoveryPlan` of
  :class:`Footstep` s.
"""

from .body import FootShape, StepBody
from .capturability import Capturability, capturability, capture_point, lipm_omega, standing_push_estimate
from .footsteps import FootPose, Footstep, FootstepPlanner, RecoveryParams, RecoveryPlan

__all__ = ["Capturability", "FootPose", "FootShape", "Footstep", "FootstepPlanner", "RecoveryParams", "RecoveryPlan",
           "StepBody", "capturability", "capture_point", "lipm_omega", "standing_push_estimate"]
