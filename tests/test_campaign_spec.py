"""Campaign files: grid and seeded random cases, keys of resolved cases, every problem reported at once."""

from __future__ import annotations

from pathlib import Path

import pytest

from gprsar.config.validator import ConfigError
from scenarios.campaign_spec import CAMPAIGN_DIR, find_campaign, load_campaign, resolved_value
from scenarios.schema import load_scenario


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text)
    return p


def test_library_campaigns_load():
    for p in sorted(CAMPAIGN_DIR.glob("*.toml")):
        c = load_campaign(p)
        assert c.cases, p
        assert len({k.key for k in c.cases}) == len(c.cases)
    smoke = load_campaign(find_campaign("smoke"))
    assert 2 <= len(smoke.cases) <= 4 and smoke.scenario_path.stem == "regress-small"


def test_grid_is_the_product_and_keys_hash_the_resolved_case(tmp_path):
    c = load_campaign(_write(tmp_path, 'scenario = "regress-small"\n'
                             '[[grid]]\npath = "WIND"\nvalues = [1, 2.0, 3]\n'
                             '[[grid]]\npath = "flight.scheme"\nvalues = ["U-20", "U-40"]\n'))
    assert c.name == "c" and c.varied == ("wind.mean_speed", "flight.scheme")
    assert [k.overrides for k in c.cases[:2]] == [{"wind.mean_speed": 1, "flight.scheme": "U-20"},
                                                  {"wind.mean_speed": 1, "flight.scheme": "U-40"}]
    assert len(c.cases) == 6
    # WIND=2 (int) and 2.0 resolve to the same scenario: same key; a re-read gives the same keys
    again = load_campaign(_write(tmp_path, 'scenario = "regress-small"\n'
                                 '[[grid]]\npath = "wind.mean_speed"\nvalues = [2]\n'
                                 '[[grid]]\npath = "flight.scheme"\nvalues = ["U-20"]\n'))
    assert again.cases[0].key == c.cases[2].key


def test_random_draws_are_seeded_and_within_bounds(tmp_path):
    text = ('scenario = "regress-small"\nseed = 5\ndraws = 6\n'
            '[[random]]\npath = "soil.layers[0].eps_r"\ndistribution = "uniform"\nlow = 3.0\nhigh = 9.0\n'
            '[[random]]\npath = "flight.scheme"\ndistribution = "choice"\nvalues = ["U-20", "U-40"]\n'
            '[[grid]]\npath = "seed"\nvalues = [1, 2]\n')
    a, b = load_campaign(_write(tmp_path, text)), load_campaign(_write(tmp_path, text))
    assert [k.key for k in a.cases] == [k.key for k in b.cases] and len(a.cases) == 12
    for case in a.cases:
        assert 3.0 <= case.overrides["soil.layers[0].eps_r"] < 9.0
        s = load_scenario(a.scenario_path, case.overrides)
        assert resolved_value(s, "soil.layers[0].eps_r") == pytest.approx(case.overrides["soil.layers[0].eps_r"])
        assert resolved_value(s, "flight.scheme") == case.overrides["flight.scheme"]


def test_every_problem_is_reported_at_once(tmp_path):
    p = _write(tmp_path, 'scenario = "regres-small"\ndraws = 0\npd_required = 2\nmetrics = ["pd", "pscr_mean"]\n'
                         'colour = 1\n[[grid]]\npath = "wind.mean_speed"\n'
                         '[[random]]\npath = "seed"\ndistribution = "normal"\n')
    with pytest.raises(ConfigError) as e:
        load_campaign(p)
    paths = {q.path for q in e.value.problems}
    assert {"scenario", "draws", "pd_required", "metrics[1]", "colour", "grid[0].values",
            "random[0].distribution"} <= paths
    text = e.value.report()
    assert "did you mean 'regress-small'" in text and "did you mean 'pscr_mean_db'" in text


def test_case_values_get_the_scenario_checks_named_by_campaign_entry(tmp_path):
    p = _write(tmp_path, 'scenario = "regress-small"\n[[grid]]\npath = "wind.mean_speed"\nvalues = [3, 45, 50]\n'
                         '[[grid]]\npath = "flight.scheme"\nvalues = ["U-20", "Z-9"]\n')
    with pytest.raises(ConfigError) as e:
        load_campaign(p)
    by_path = {q.path: q for q in e.value.problems}
    assert set(by_path) == {"grid[0].values", "grid[1].values"}
    assert "wind.mean_speed" in by_path["grid[0].values"].hint and "case(s)" in by_path["grid[0].values"].hint
    assert by_path["grid[0].values"].line == 4  # the line of the values in the campaign file
    assert len([q for q in e.value.problems if q.path == "grid[0].values"]) == 2  # 45 and 50, each once


def test_gprtwin_campaign_validate_and_a_bad_file(tmp_path, capsys):
    from scenarios.cli import main

    assert main(["campaign", "smoke", "--validate"]) == 0
    err = capsys.readouterr().err
    assert "OK, 2 case(s) of regress-small.toml" in err and "wind.mean_speed=8.0" in err
    bad = _write(tmp_path, 'scenario = "regress-small"\ndraws = 0\n')
    assert main(["campaign", str(bad)]) == 2
    assert "draws: expected an integer" in capsys.readouterr().err
    assert main(["campaign", "no-such-campaign"]) == 2


def test_readme_campaign_example_is_valid(tmp_path):
    import re

    text = (CAMPAIGN_DIR.parent / "README.md").read_text()
    m = re.search(r"## Campaigns \(many cases of one scenario\)\n.*?```toml\n(.*?)```", text, re.S)
    c = load_campaign(_write(tmp_path, m.group(1)))
    assert c.name == "wind" and len(c.cases) == 3 and c.varied == ("wind.mean_speed", "sensors.rtk.sigma_h")
