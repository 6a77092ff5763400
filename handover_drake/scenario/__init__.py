"""Scenarios: settings (:mod:`.config`), the station and diagram, and :func:`simulate`."""

from handover_drake.scenario.config import (
    Scenario,
    load_scenario,
    preset_names,
    scenario_from_yaml,
)
