"""branch_map: the figure and CSV of every steady response over a range of speeds."""

import csv

from ked_twin.branch_map import main


def test_branch_map_over_a_multistable_speed(tmp_path):
    assert main(["--from", "170", "--to", "180", "--step", "5", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "branch_map.csv").open()))
    assert (tmp_path / "branch_map.png").stat().st_size > 10_000
    at = {r: [x for x in rows if float(x["rpm"]) == r] for r in (170.0, 175.0, 180.0)}
    assert all(at.values())
    # 175 rpm: a repeating branch and a rattling one (README: the branch map)
    b175 = {(x["branch"], x["periodic"]) for x in at[175.0]}
    assert {p for _, p in b175} == {"0", "1"}, b175


def test_branch_map_refuses_a_bad_range(tmp_path, capsys):
    assert main(["--from", "300", "--to", "200", "--out", str(tmp_path)]) == 2
    assert "branch_map:" in capsys.readouterr().err
