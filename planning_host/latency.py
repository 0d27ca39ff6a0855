"""Latency compensation: plan from the state the robot will be in when the command acts.

A plan started from the estimate of time s reaches the robot's controller at about
s + (age of the estimate) + (solve time) + (transport), and until then the robot keeps executing
the previous command. :func:`predict_state` moves the initial condition over that interval along
the last reactive plan (what the robot has been told to do meanwhile):

    x_pred[i] = x0[i] + (p(a - lead_prev) - p(s - lead_prev))[i]   for i in q_x, q_y, q_z, q_phi

with p the last plan's interpolated state (``Plan.state_at``), s the estimate's stamp, a the time
the new command will act and ``lead_prev`` the lead the last plan was itself made with (its node 0
stands for the time stamp + lead_prev). Velocities are left as the caller set them (the planner's
initial-velocity policy). Without a plan, or where the plan does not cover the interval (it holds
its last node), the position does not move: the robot is taken to stay where it was told to stop.
"""

from __future__ import annotations

import math

import numpy as np

PREDICTED = (0, 1, 2, 3)  # q_x, q_y, q_z, q_phi


def predict_state(x0: np.ndarray, last_plan, from_s: float, act_s: float, plan_lead_s: float = 0.0) -> np.ndarray:
    """``x0`` (estimate at ``from_s``) moved to ``act_s`` along ``last_plan`` (see module docstring).

    ``last_plan`` is a ``planning_host.planners.Plan`` (anything with ``state_at(t)``) or None.
    Raises ValueError on non-finite input or ``act_s < from_s``."""
    x = np.array(x0, dtype=np.float64).reshape(-1)
    if x.shape[0] != 8 or not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be 8 finite numbers, got {x0!r}")
    for name, v in (("from_s", from_s), ("act_s", act_s), ("plan_lead_s", plan_lead_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {v!r}")
    if act_s < from_s:
        raise ValueError(f"act_s {act_s} is before the estimate's time {from_s}")
    if last_plan is None or act_s == from_s:
        return x
    delta = last_plan.state_at(act_s - plan_lead_s) - last_plan.state_at(from_s - plan_lead_s)
    x[list(PREDICTED)] += delta[list(PREDICTED)]
    return x
