"""The kitting task's fixed structure: spots, chains, states and action codes.

Twenty subtasks in four workspaces of five spots; subtask ``i`` is workspace
``i // 5``, spot ``i % 5`` (0-based). Spot ``k`` of a workspace may be filled
only when spot ``k - 1`` holds a block. The integer codes below are shared by
the jitted core and the host-side planner, which exchange plain arrays.
"""

from __future__ import annotations

import numpy as np

N_WORKSPACES = 4
SPOTS_PER_WORKSPACE = 5
N_SPOTS = N_WORKSPACES * SPOTS_PER_WORKSPACE

COLORS = ("green", "orange", "pink", "blue")
N_COLORS = len(COLORS)

# Subtask states (the kitting room, paper §IV-A).
INITIAL = 0
ASSIGNED_HUMAN = 1  # the robot assigned it to the human (R2)
ASSIGNED_ROBOT_CORRECT = 2  # the human assigned it to the robot naming the right color (H2)
ASSIGNED_ROBOT_WRONG = 3  # ... naming a wrong color
MISPLACED = 4  # a wrong block is on the spot
PLACED_CORRECT = 5
STATE_NAMES = (
    "initial",
    "assigned_to_human",
    "assigned_to_robot_correct",
    "assigned_to_robot_wrong",
    "misplaced",
    "placed_correct",
)

# Who is physically working on a spot right now.
BUSY_NONE = 0
BUSY_HUMAN = 1
BUSY_ROBOT = 2

# Robot physical actions a plan can start (the agents' actions, paper §IV-A codes).
R_NONE = 0  # wait
R_DO = 1  # R1: place a block itself (also on a spot it had assigned to the human)
R_RETURN = 3  # R3: return a wrong block from the shared area
R_DO_ASSIGNED = 4  # R4: do a correct subtask the human assigned

# Human actions (the agents' actions, paper §IV-A codes); 0 = none / waiting.
H_NONE = 0
H_DO = 1
H_ASSIGN = 2
H_RETURN = 3
H_DO_ASSIGNED = 4
H_REJECT = 6

# Classes of following observations (the paper's belief updates, §IV-B); 0 = empty history slot.
F_ASSIGN = 1  # F1: assigned a subtask to the robot (leading)
F_FOLLOW = 2  # F2: did a robot-assigned subtask (following)
F_OTHER = 3  # F3: did something else while assignments were pending (leading)

# Classes of error observations; 0 = empty history slot.
E_WRONG = 1  # M1
E_CORRECT = 2  # M2

# Episode status.
RUNNING = 0
DONE = 1
TIMEOUT = 2
STUCK = 3
STATUS_NAMES = ("running", "done", "timeout", "stuck")


def human_walks(act):
    """Whether human action codes ``act`` (numpy or JAX) walk to a table and back: H1, H4, H3."""
    return (act == H_DO) | (act == H_DO_ASSIGNED) | (act == H_RETURN)


def predecessor() -> np.ndarray:
    """Index of each spot's predecessor in its chain, -1 for the first spot."""
    idx = np.arange(N_SPOTS)
    return np.where(idx % SPOTS_PER_WORKSPACE == 0, -1, idx - 1)


def successor() -> np.ndarray:
    """Index of each spot's successor in its chain, -1 for the last spot."""
    idx = np.arange(N_SPOTS)
    return np.where(idx % SPOTS_PER_WORKSPACE == SPOTS_PER_WORKSPACE - 1, -1, idx + 1)
