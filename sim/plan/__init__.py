"""Survey planning: U-dx / 3X-dx sweep patterns, flight time, battery split, QGC .plan and MAVLink export.

`python -m sim.plan --scheme U-20 --area 4.5x12 --array array-3x4 --height 1.5 --speed 0.5 --out plan.plan`
"""

from sim.plan.battery import SEED001_LIKE_BATTERY, BatterySpec, momentum_hover_power, split_flights
from sim.plan.flight_time import FlightTime, FlightTimeModel, mission_time, trapezoid_time
from sim.plan.mission_items import (MissionCommand, messages_from_json, messages_to_json, mission_commands,
                                    mission_item_int_messages, write_mission_items)
from sim.plan.qgc_plan import (QGCPlanError, plan_to_qgc, qgc_to_plan, read_qgc_plan, read_qgc_plans, write_qgc_plan,
                               write_qgc_plans)
from sim.plan.survey_plan import SurveyPlan, Sweep
from sim.plan.sweep_patterns import (cmp_offsets_across, lambda_min, parse_area, parse_scheme, plan_survey,
                                     sweep_count_edge_to_edge)

__all__ = [
    "BatterySpec", "FlightTime", "FlightTimeModel", "MissionCommand", "QGCPlanError",
    "SEED001_LIKE_BATTERY", "Sweep", "SurveyPlan", "cmp_offsets_across", "lambda_min",
    "messages_from_json", "messages_to_json", "mission_commands", "mission_item_int_messages", "mission_time",
    "momentum_hover_power", "parse_area", "parse_scheme", "plan_survey", "plan_to_qgc", "qgc_to_plan",
    "read_qgc_plan", "read_qgc_plans", "split_flights", "sweep_count_edge_to_edge", "trapezoid_time",
    "write_mission_items", "write_qgc_plan", "write_qgc_plans",
]
