"""scenarios: scenario files, their loader, the runner and the ``patternbench`` CLI."""

from .loader import Scenario, ScenarioError, bundled_scenarios, load_scenario, parse_scenario

__all__ = ["Scenario", "ScenarioError", "bundled_scenarios", "load_scenario", "parse_scenario"]
