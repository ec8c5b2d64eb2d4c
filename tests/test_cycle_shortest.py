"""The shortest work-cycle move (`jaxdp.cycle.shortest_cycle`, `jaxdp cycle --shortest`):
maneuver B's start and goal as payload points over the default site. The bracket is checked
against its own history and re-planned apart from the search with `plan_cycle`; with verdicts
that are not monotone in tf (a stand-in for plan_cycle), the move returned is still the one
judged ok at the shortest tf judged ok."""

import json
import math

import jax.numpy as jnp
import pytest

import jaxdp
from jaxdp import cli
from jaxdp.cycle import CycleMove, default_site, plan_cycle, shortest_cycle
from jaxdp.cycle import shortest as SH
from jaxdp.model.maneuvers import Maneuver, maneuver
from jaxdp.search import time_bounds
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


#: Maneuver B's joints, its straight move's bang-bang bound [s], and the path's timing [s] the
#: stand-in gives (twice the bound).
_B = maneuver("B")
BANG_BANG = float(time_bounds(Maneuver(_B.q0, _B.qf, _B.tf, jnp.zeros(4)),
                              jaxdp.CraneParams()).bang_bang)
PATH_TF = 2.0 * BANG_BANG


def _search(monkeypatch, verdict, **options):
    """shortest_cycle with plan_cycle replaced by `verdict(tf) -> ok` (the path's timing
    PATH_TF where tf is None; a CycleMove of tf, ok, reasons and maneuver only, what the
    search reads), and its calls' tf."""
    asked = []

    def fake(site, pick, drop, params, *, tf=None, check=None, **kw):
        tf = PATH_TF if tf is None else float(tf)
        asked.append(tf)
        ok = bool(verdict(tf))
        return CycleMove(**{**dict.fromkeys(CycleMove._fields), "tf": tf, "ok": ok,
                            "reasons": () if ok else ("limits exceeded",), "maneuver": Maneuver(
                                _B.q0, _B.qf, jnp.asarray(tf), jnp.zeros(4))})

    monkeypatch.setattr(SH, "plan_cycle", fake)
    return shortest_cycle(SITE, PICK, DROP, **options), asked


def _read_off_the_verdicts(r, asked):
    """The result is the history's: the move at the shortest tf judged ok, the longest tf
    judged not ok below it, every plan recorded."""
    assert list(r.tried_tf) == asked and r.bang_bang == pytest.approx(BANG_BANG)
    oks = [t for t, ok in zip(r.tried_tf, r.tried_ok) if ok]
    if not oks:
        assert not r.found and math.isnan(r.tf_min) and r.move.tf == r.tried_tf[-1]
        return
    assert r.found and r.move.ok and r.move.tf == r.tf_min == min(oks)
    below = [t for t, ok in zip(r.tried_tf, r.tried_ok) if not ok and t < r.tf_min]
    assert r.tf_below == max(below, default=r.bang_bang)


def test_a_monotone_verdict_is_bracketed_within_rel_tol(monkeypatch):
    edge = 1.3 * BANG_BANG
    r, asked = _search(monkeypatch, lambda tf: tf >= edge, rel_tol=0.02)
    _read_off_the_verdicts(r, asked)
    assert r.tf_below < edge <= r.tf_min <= r.tf_below * 1.02


def test_ok_only_at_the_paths_timing_returns_it(monkeypatch):
    """Every tf but the path's own is not ok (the upper end of the bracket only): the search
    bisects down to rel_tol below it and returns the path's timing's move."""
    r, asked = _search(monkeypatch, lambda tf: tf == PATH_TF, rel_tol=0.05)
    _read_off_the_verdicts(r, asked)
    assert r.tf_min == PATH_TF and PATH_TF / 1.05 <= r.tf_below < PATH_TF


def test_ok_at_one_longer_tf_only_returns_it(monkeypatch):
    """Not ok at the path's timing, ok at the first longer tf only (not ok above it, nor
    between): that tf's move."""
    once = PATH_TF * 1.25
    r, asked = _search(monkeypatch, lambda tf: tf == once, rel_tol=0.05)
    _read_off_the_verdicts(r, asked)
    assert r.tf_min == once and r.tf_below >= PATH_TF


def test_a_band_not_ok_in_between_leaves_an_ok_local_edge(monkeypatch):
    """Ok from 1.1 x the bound, but not ok in a band about the first bisection's tf: the
    search returns an ok move above the band with a tf not ok within rel_tol below it (the
    shorter ok moves below the band are not found, as the docstring says)."""
    mid = math.sqrt(BANG_BANG * PATH_TF)
    band = (0.95 * mid, 1.1 * mid)
    r, asked = _search(monkeypatch, lambda tf: tf >= 1.1 * BANG_BANG
                       and not band[0] < tf < band[1], rel_tol=0.02)
    _read_off_the_verdicts(r, asked)
    assert band[1] <= r.tf_min <= r.tf_below * 1.02 and band[0] < r.tf_below < band[1]


def test_verdicts_at_random_are_read_off_as_judged(monkeypatch):
    """Verdicts with no order in tf at all, and a plan budget that runs out: the result is
    still the history's (or none found)."""
    import random

    for seed in range(20):
        rng = random.Random(seed)
        memo = {}
        r, asked = _search(monkeypatch, lambda tf: memo.setdefault(tf, rng.random() < 0.5),
                           rel_tol=0.02, max_plans=rng.choice([2, 5, 12]))
        _read_off_the_verdicts(r, asked)
        assert len(asked) <= 12


def test_none_ok_is_not_found(monkeypatch):
    r, asked = _search(monkeypatch, lambda tf: False, max_plans=12)
    _read_off_the_verdicts(r, asked)
    assert max(asked) <= 3.0 * PATH_TF * (1 + 1e-12) and r.tf_below == max(asked)
