"""``hrcsim offline``: the makespan-optimal allocation of the configured scenario, as JSON."""

from __future__ import annotations

import json

from hrcsim.app.configs import compose, prepare
from hrcsim.model import scenario
from hrcsim.planning import offline as offline_plan


def run_offline(overrides: list[str]) -> str:
    obj = prepare(compose(overrides))
    scen = scenario.build(obj.scenario, obj.robot, float(obj.planner.assumed_human_speed))
    return json.dumps(offline_plan.offline_allocation(scen, float(obj.human.speed), obj.solver))
