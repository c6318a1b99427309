"""Flight twin: the MuJoCo survey multirotor flying a SurveyPlan through wind on its estimated state.

airframe (M600 Pro-class parameters) -> mjcf (model) -> aerodynamics (xfrc_applied wrench) -> estimator
(RTK + IMU + rangefinder) -> controller (cascade + mixer) on reference (path from the plan); simulate.fly_survey
runs it and returns a flight_log.FlightLog; realism evaluates it (figures: scenarios.figures; speed benchmark:
scenarios.benchmarks.flight).
"""
