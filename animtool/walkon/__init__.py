"""Walk on: after a recovery, return into the captured walk and go on walking.

:mod:`.cycle` extracts a loopable gait cycle from a retargeted walk, :mod:`.match` finds
the cycle frame that best matches a recovered state (motion-matching features),
:mod:`.blend` blends into it (pace warp, inertialization, feet held on the floor) and
continues the looped walk, :mod:`.variants` makes time-scaled and mirrored walks,
:mod:`.judge` measures slide and sole depth as ``animtool check`` does.

The call a generator makes once its recovery steps have landed::

    cycle = extract_cycle(rig, walk, straight=True)        # once per walk
    wo = walk_on(rig, cycle, State(t, q, v), feet_down, end_s, fps)
    wo.q, wo.modes, wo.contacts, wo.report()
"""

from .blend import State, WalkOn, walk_on
from .cycle import GaitCycle, extract_cycle, loop
from .match import Matcher, MatchResult
from .variants import mirrored, time_scaled

__all__ = ["GaitCycle", "MatchResult", "Matcher", "State", "WalkOn", "extract_cycle", "loop", "mirrored",
           "time_scaled", "walk_on"]
