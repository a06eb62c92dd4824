"""What the scooter rides through: the paper's scenarios, scenario files, random sidewalks, ETH/UCY replay windows."""

from ecas_mj.scenarios.embedded import (EMBEDDED, crossing_scenario, get_scenario, load_scenario_file, parallel_scenario,
                                        random_sidewalk, save_scenario_file, scenario_from_dict, scenario_names)
from ecas_mj.scenarios.setup import ScenarioSpec, Setup, build_setup, default_time_limit
from ecas_mj.scenarios.windows import (BENCH_SCENES, FAMILIES, HELD_OUT_SEEDS, TUNING_SEEDS, benchmark_windows,
                                       straight_conflict)

__all__ = ["EMBEDDED", "crossing_scenario", "get_scenario", "load_scenario_file", "parallel_scenario", "random_sidewalk",
           "save_scenario_file", "scenario_from_dict", "scenario_names", "ScenarioSpec", "Setup", "build_setup", "default_time_limit",
           "BENCH_SCENES", "FAMILIES", "HELD_OUT_SEEDS", "TUNING_SEEDS", "benchmark_windows", "straight_conflict"]
