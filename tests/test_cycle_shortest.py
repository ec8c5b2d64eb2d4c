"""The shortest work-cycle move (`jaxdp.cycle.shortest_cycle`, `jaxdp cycle --shortest`):
maneuver B's start and goal as payload points over the default site. The bracket is checked
against its own history and re-planned apart from the search with `plan_cycle`."""

import json

import pytest

from jaxdp import cli
from jaxdp.cycle import default_site, plan_cycle, shortest_cycle
from jaxdp.validation import SettingError

SITE = default_site()
N = 60
PICK, DROP = (4.24, 0.0, 1.72), (4.13, 4.13, -0.2)
CLI_POINTS = ["--pick", *map(str, PICK), "--drop", *map(str, DROP)]


@pytest.fixture(scope="module")
def shortest():
    return shortest_cycle(SITE, PICK, DROP, steps=N, rel_tol=0.05)


def test_the_bracket_is_an_ok_move_above_one_that_is_not(shortest):
    r = shortest
    assert r.found and r.move.ok and r.move.tf == pytest.approx(r.tf_min)
    # no move within the limits is shorter than the bang-bang bound; the path's timing is
    # where the search starts, and the constrained plan rounds the path's corners to beat it
    assert r.bang_bang <= r.tf_below < r.tf_min <= r.path_tf
    assert r.tf_min < 0.9 * r.path_tf
    assert r.tf_min <= r.tf_below * 1.05 or len(r.tried_tf) == 12
    tried = dict(zip(r.tried_tf, r.tried_ok))
    assert tried[r.tf_min] is True
    assert r.tf_below == r.bang_bang or tried[r.tf_below] is False
    assert all(ok for t, ok in tried.items() if t >= r.tf_min)  # the bisection's assumption
    assert len(r.tried_reasons) == len(r.tried_tf)
    assert all((reasons == ()) == ok for reasons, ok in zip(r.tried_reasons, r.tried_ok))


def test_the_shortest_move_planned_again_alone_is_the_same(shortest):
    again = plan_cycle(SITE, PICK, DROP, steps=N, tf=shortest.tf_min)
    assert again.ok
    assert again.min_clearance_m == pytest.approx(shortest.move.min_clearance_m, abs=1e-9)
    assert again.residual_sway_deg == pytest.approx(shortest.move.residual_sway_deg, abs=1e-4)


@pytest.mark.parametrize("options, name", [
    (dict(rel_tol=0.0), "rel_tol"), (dict(rel_tol=1.0), "rel_tol"), (dict(growth=1.0), "growth"),
    (dict(max_plans=0), "max_plans"), (dict(max_tf=-1.0), "max_tf"), (dict(tf=3.0), "tf"),
    (dict(steps=1), "steps"),
])
def test_bad_settings_are_named(options, name):
    with pytest.raises(SettingError) as e:
        shortest_cycle(SITE, PICK, DROP, **options)
    assert e.value.name == name


def test_command_shortest_reports_the_search(shortest, tmp_path):
    out = tmp_path / "result.json"
    rc = cli.main(["cycle", *CLI_POINTS, "--steps", str(N), "--shortest", "--shortest-tol",
                   "0.05", "--no-files", "--json", str(out), "--quiet"])
    s = json.loads(out.read_text())
    assert rc == 0 and s["ok"]
    assert s["shortest"]["tf_min_s"] == pytest.approx(shortest.tf_min, rel=1e-12)
    assert s["tf_s"] == pytest.approx(shortest.tf_min, rel=1e-12)
    assert [t["tf_s"] for t in s["shortest"]["tried"]] == pytest.approx(list(shortest.tried_tf))
    assert s["shortest"]["bang_bang_s"] <= s["shortest"]["tf_below_s"] < s["tf_s"]


@pytest.mark.parametrize("argv, words", [
    (["--tf", "3", "--shortest"], ["--tf", "--shortest"]),
    (["--shortest", "--shortest-tol", "0"], ["--shortest-tol", "(0, 1)"]),
])
def test_bad_flags_exit_2(argv, words, capsys, tmp_path):
    rc = cli.main(["cycle", *CLI_POINTS, *argv, "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err
    assert rc == 2 and all(w in err for w in words), err
    assert not (tmp_path / "never").exists()
