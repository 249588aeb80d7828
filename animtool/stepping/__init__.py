"""Mode 2, the step (paper sec. 3.4): when planted balance fails, one step saves the fall.

``params`` (every parameter, with its reason), ``ipm`` (eqs. 16-18), ``swing`` (the
B-spline), ``legs`` and ``ik`` (fig. 10's IK on the rig), ``planner`` (which foot, where,
whether it can work), ``upper_body`` (the step's QP, eqs. 20-21), ``runner`` (mode 2 per
simulation step). The orchestrator is :mod:`animtool.generate`.
"""
