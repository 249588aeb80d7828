"""Footstep recovery from the capture point: N-step capturability and a re-planning footstep planner."""
