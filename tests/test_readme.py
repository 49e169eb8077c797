"""The README stays true: its parameter table is the one the code declares, and the installed
paper params file is the paper scenario."""

from __future__ import annotations

from pathlib import Path

import yaml

from hazard_core.scenario import load_scenario
from hazard_msgs_py.params import markdown_table, params_yaml

ROOT = Path(__file__).resolve().parents[1]


def test_readme_parameter_table_is_the_declared_one() -> None:
    readme = (ROOT / "README.md").read_text()
    table = markdown_table()
    stale = [row for row in table.splitlines() if row not in readme]
    assert table in readme, (
        "README parameter table is stale: paste `python -m hazard_msgs_py.params`; rows not in "
        f"the README: {stale[:5]}")


def test_readme_recorder_table_is_the_declared_one() -> None:
    from hazard_bag.recorder_node import parameter_table

    assert parameter_table() in (ROOT / "README.md").read_text(), (
        "README recorder parameter table is stale: paste hazard_bag.recorder_node."
        "parameter_table()")


def test_readme_gives_the_two_setup_commands() -> None:
    readme = (ROOT / "README.md").read_text()
    assert "make demo" in readme and "make test" in readme


def test_shipped_params_file_is_the_paper_scenario() -> None:
    shipped = (ROOT / "src/hazard_plant/config/paper.yaml").read_text()
    assert yaml.safe_load(shipped) == yaml.safe_load(params_yaml(load_scenario("paper")))
