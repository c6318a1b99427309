"""Contract over every shipped file: each library scenario and each scenarios/examples/*.toml loads with its own
loader, is dumped with every key explicit and reloads to the same object (no hard-coded names)."""

import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from gprsar.config.scene_schema import load_targets_file, read_scene_file, scene_file_to_toml, targets_file_to_toml
from gprsar.config.validator import ConfigError
from scenarios.overrides import SCENARIO_DIR, available_scenarios, find_scenario
from scenarios.schema import load_scenario, scenario_to_dict, scenario_to_toml

EXAMPLES = sorted((SCENARIO_DIR / "examples").glob("*.toml"))


def _loads(loader, path: Path) -> bool:
    try:
        loader(path)
    except ConfigError:
        return False
    return True


def kinds_of(path: Path) -> set[str]:
    """The formats a file is valid in: 'scenario', 'scene' (scene sections) and / or 'targets' (a surveyed lane)."""
    loaders = {"scenario": load_scenario, "scene": read_scene_file, "targets": load_targets_file}
    return {k for k, f in loaders.items() if _loads(f, path)}


def test_the_registry_is_not_empty_and_every_name_resolves():
    names = available_scenarios()
    assert {"landmines", "ied", "initial", "regress-small"} <= set(names)
    assert all(find_scenario(n) == SCENARIO_DIR / f"{n}.toml" for n in names)
    kinds = [kinds_of(p) for p in EXAMPLES]
    assert all(kinds), [p.name for p, k in zip(EXAMPLES, kinds) if not k]  # every example is valid somewhere
    assert set().union(*kinds) == {"scenario", "scene", "targets"}


def _scenario_round_trip(path: Path, tmp_path: Path) -> None:
    s = load_scenario(path)
    out = tmp_path / path.name
    out.write_text(scenario_to_toml(s))
    assert load_scenario(out) == replace(s, source_path=out)
    assert tomllib.loads(out.read_text()) == scenario_to_dict(s)


@pytest.mark.parametrize("name", available_scenarios())
def test_library_scenario_round_trips(name, tmp_path):
    _scenario_round_trip(find_scenario(name), tmp_path)


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_file_round_trips_in_every_format_it_is_valid_in(path, tmp_path):
    kinds = kinds_of(path)
    assert kinds, f"{path.name} is valid in no format"
    out = tmp_path / path.name
    if "scenario" in kinds:
        _scenario_round_trip(path, tmp_path)
    if "scene" in kinds:
        f = read_scene_file(path)
        out.write_text(scene_file_to_toml(f))
        assert read_scene_file(out) == f
    if "targets" in kinds:
        targets = load_targets_file(path)
        out.write_text(targets_file_to_toml(targets, path.stem))
        assert load_targets_file(out) == targets
