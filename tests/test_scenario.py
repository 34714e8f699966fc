"""Tests of reference.scenario: TOML scenarios of Section 4, their validation, translation and permutation.

Every bad input must raise :class:`ScenarioError` whose message names the key
(as written in the file: ``network.delay_ac.high``, ``robots[0].path.kind``)
and the expected value; the start checks of the simulator (a robot inside an
obstacle, two robots on one spot) likewise.  Values are checked against the
paper's Section 4 and against the file's own comments.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from reference.exceptions import ScenarioError
from reference.scenario import (
    ControllerParams,
    NetworkParams,
    PlannerParams,
    PlantParams,
    RobotParams,
    load_scenario,
    permute_scenario,
    scenario_from_dict,
    translate_scenario,
)
from reference.assemble import run_scenario

PAPER = Path(__file__).resolve().parent.parent / "validation" / "scenarios" / "paper.toml"


def base():
    """A valid three-robot scenario touching every table."""
    return {
        "duration": 1.0,
        "controller": {"delta": 0.01, "lambda": -10.0, "q_weight": 1.0, "rc1": 0.9, "rc2": 0.75},
        "fixed": {"alpha": -5.0, "k": -1.0},
        "network": {
            "delay_ac": {"kind": "uniform", "low": 0.02, "high": 0.03},
            "delay_ca": {"kind": "constant", "value": 0.01},
            "tau_ca_bar": 0.025,
            "loss": 0.0,
            "seed": 1,
            "on_missing": "zero",
        },
        "robot": {"d": 0.1},
        "planner": {"sensing_range": 0.95, "clearance": 1.0},
        "plant": {"kind": "kinematic", "step": 0.001},
        "robots": [
            {"path": {"kind": "arc", "center": [0.0, 0.0], "radius": 3.0, "start_deg": 180.0, "end_deg": 0.0, "duration": 18.0}},
            {"path": {"kind": "line", "start": [0.0, 5.0], "end": [4.0, 5.0], "duration": 4.0}, "start": [-0.2, 5.1, 10.0]},
            {"path": {"kind": "line", "start": [0.0, 8.0], "end": [4.0, 8.0], "duration": 4.0}},
        ],
        "obstacles": [{"rect": [1.0, 1.0, 1.5, 1.5]}],
        "outages": [{"robot": 1, "start": 0.2, "end": 0.4}],
    }


def mutate(path, value):
    """``base()`` with the entry at ``path`` (keys / indices) set to ``value`` (``DELETE``: removed)."""
    d = base()
    node = d
    for p in path[:-1]:
        node = node[p]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


DELETE = object()

# (where, value, fragments the message must contain: the key, then the expected value, then what was found)
BAD = [
    (("duration",), "20", ["duration", "expected a number", "'20'"]),
    (("duration",), True, ["duration", "expected a number", "True"]),
    (("duration",), -1.0, ["duration", "expected > 0", "-1.0"]),
    (("duration",), 0.0, ["duration", "expected > 0", "0.0"]),
    (("duration",), math.nan, ["duration", "expected a finite number"]),
    (("durration",), 20.0, ["top level", "unknown key(s) durration", "expected only", "duration", "robots"]),
    (("controller", "delta"), 0.0, ["controller.delta", "expected > 0"]),
    (("controller", "lambda"), 1.0, ["controller.lambda", "expected < 0", "1.0"]),
    (("controller", "rc1"), -0.9, ["controller.rc1", "expected > 0"]),
    (("controller", "rc2"), 0.0, ["controller.rc2", "expected > 0", "0.0"]),
    (("controller", "foo"), 1, ["controller", "unknown key(s) foo", "expected only", "delta"]),
    (("robots",), DELETE, ["robots", "expected at least one [[robots]]", "None"]),
    (("robots",), [], ["robots", "expected at least one [[robots]]", "[]"]),
    (("robots", 0, "path"), DELETE, ["robots[0].path", "required key missing", "arc or line"]),
    (("robots", 0, "path", "kind"), DELETE, ["robots[0].path.kind", "required key missing", "arc", "line"]),
    (("robots", 0, "path", "kind"), "spline", ["robots[0].path.kind", "expected one of 'arc', 'line'", "'spline'"]),
    (("robots", 0, "path", "radius"), 0.0, ["robots[0].path.radius", "expected > 0"]),
    (("robots", 0, "path", "colour"), "red", ["robots[0].path", "unknown key(s) colour", "expected only", "radius"]),
    (("robots", 1, "path", "end"), [0.0, 5.0], ["robots[1].path", "expected a point different from start"]),
    (("robots", 1, "start"), [0.0, 5.0], ["robots[1].start", "expected 3 numbers", "2"]),
    (("robots", 1, "start"), [0.0, "x", 1.0], ["robots[1].start", "expected a list of numbers"]),
    (("robots", 2, "speed"), 1.0, ["robots[2]", "unknown key(s) speed", "expected only", "path", "start"]),
    (("fixed", "alpha"), [-5.0, -5.0], ["fixed.alpha", "expected a number or a list of 3 numbers"]),
    (("fixed", "alpha"), [-5.0, True, -5.0], ["fixed.alpha", "expected a number or a list of 3 numbers"]),
    (("fixed", "k"), [[0, 1], [1, 0]], ["fixed.k", "3 x 3"]),
    (("fixed", "k"), [[0, "x", 0], [0, 0, 0], [0, 0, 0]], ["fixed.k", "3 x 3 list of lists of numbers", "'x'"]),
    (("network", "loss"), 1.5, ["network.loss", "expected <= 1", "1.5"]),
    (("network", "loss"), -0.1, ["network.loss", "expected >= 0", "-0.1"]),
    (("network", "delay_ac", "high"), 0.01, ["network.delay_ac.high", "expected >= low = 0.02", "0.01"]),
    (("network", "delay_ac", "kind"), "gauss", ["network.delay_ac.kind", "expected one of", "'gauss'"]),
    (("network", "delay_ac"), {"kind": "constant"}, ["network.delay_ac.value", "required key missing"]),
    (("network", "delay_ca"), {"kind": "constant", "value": -0.01}, ["network.delay_ca.value", "expected >= 0"]),
    (("network", "delay_ca"), {"kind": "trace", "values": []}, ["network.delay_ca.values", "non-empty"]),
    (("network", "tau_ca_bar"), -0.025, ["network.tau_ca_bar", "expected >= 0"]),
    (("network", "seed"), 1.5, ["network.seed", "expected an integer", "1.5"]),
    (("network", "seed"), -1, ["network.seed", "expected >= 0", "-1"]),
    (("network", "on_missing"), "keep", ["network.on_missing", "'zero', 'hold'", "'keep'"]),
    (("network", "jitter"), 0.1, ["network", "unknown key(s) jitter", "expected only", "loss"]),
    (("robot", "d"), 0.0, ["robot.d", "expected > 0"]),
    (("plant", "step"), 0.01, ["plant.step", "expected <= 0.001", "0.01"]),
    (("plant", "kind"), "webots", ["plant.kind", "'kinematic', 'mujoco'", "'webots'"]),
    (("obstacles", 0, "rect"), [1.5, 1.0, 1.0, 1.5], ["obstacles[0].rect", "xmax > xmin", "[1.5, 1.0, 1.0, 1.5]"]),
    (("obstacles", 0, "rect"), [1.0, 1.0, 1.5], ["obstacles[0].rect", "expected 4 numbers", "3"]),
    (("obstacles", 0), {}, ["obstacles[0].rect", "required key missing"]),
    (("outages", 0, "end"), 0.1, ["outages[0].end", "expected >= start = 0.2", "0.1"]),
    (("outages", 0, "robot"), 3, ["outages[0].robot", "robot index in 0..2", "3"]),
    (("outages", 0, "robot"), DELETE, ["outages[0].robot", "robot index in 0..2", "None"]),
    (("outages", 0, "start"), DELETE, ["outages[0].start", "required key missing"]),
    (("mpc",), 3, ["mpc", "expected a table", "3"]),
    (("planner",), 0.95, ["planner", "expected a table", "0.95"]),
]


def test_base_scenario_is_valid():
    sc = scenario_from_dict(base())
    assert sc.n_robots == 3 and sc.outages == ((1, 0.2, 0.4),)


@pytest.mark.parametrize("where, value, fragments", BAD, ids=[".".join(map(str, w)) + f"={v!r}"[:40] for w, v, _ in BAD])
def test_bad_key_raises_naming_the_key_and_the_expected_value(where, value, fragments):
    data = mutate(where, value)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(fragments[0]), msg  # the key comes first
    for frag in fragments[1:]:
        assert frag in msg, f"{frag!r} not in {msg!r}"


def test_missing_file_and_bad_toml_raise_naming_the_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match=r"scenario file: expected an existing file, got '.*nope\.toml' \(not found\)"):
        load_scenario(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 3\n")
    with pytest.raises(ScenarioError, match=r"scenario file '.*bad\.toml': invalid TOML"):
        load_scenario(bad)


@pytest.mark.parametrize(
    "start, fragments",
    [
        # robot 0's offset point (wheel centre + d along the heading) inside obstacles[0] = [1, 1, 1.5, 1.5]
        ([1.1, 1.2, 0.0], ["robots[0].start", "outside every obstacle", "obstacles[0]"]),
        # robot 0's offset point exactly on robot 2's starting point (0, 8): on top of each other
        ([-0.1, 8.0, 0.0], ["robots[2].start", "expected robots apart", "on top of robot 0"]),
    ],
)
def test_bad_start_is_refused_before_the_run(start, fragments):
    data = base()
    data["robots"][0]["start"] = start
    sc = scenario_from_dict(data)  # a valid file: the check needs the geometry, so run_scenario() makes it
    with pytest.raises(ScenarioError) as info:
        run_scenario(sc, "auxiliary", duration=0.01)
    msg = str(info.value)
    assert msg.startswith(fragments[0])
    for frag in fragments[1:]:
        assert frag in msg


def test_defaults_are_the_paper_section4_values():
    sc = scenario_from_dict({"robots": base()["robots"][:1]})
    # Section 4: Lambda = -10 I, Tp = 0.1, Q = I, Rc1 = 0.9, Rc2 = 0.75; total delay 0.05 s on average
    assert (sc.controller.lam, sc.controller.q_weight) == (-10.0, 1.0)
    assert (sc.controller.rc1, sc.controller.rc2) == (0.9, 0.75)
    net = sc.network
    assert (net.delay_ac.low + net.delay_ac.high) / 2 + net.tau_ca_bar == pytest.approx(0.05)
    assert sc.duration == 20.0 and sc.obstacles.shape == (0, 4) and sc.outages == ()
    assert sc.controller == ControllerParams() and sc.robot == RobotParams() and sc.planner == PlannerParams()
    assert sc.plant == PlantParams() and sc.network == NetworkParams()
    assert sc.starts == (None,)


def test_paper_file_matches_section4_and_its_comments():
    sc = load_scenario(PAPER)
    assert sc.n_robots == 3 and sc.duration == 20.0
    assert sc.controller == ControllerParams(delta=0.01, lam=-10.0, q_weight=1.0, rc1=0.9, rc2=0.75)
    assert [p.params["radius"] for p in sc.paths] == [3.0, 4.5, 6.0]
    # the comments: rectangles of half-width 0.3 m centred at polar (6.6 m, 140 deg) and (3.75 m, 60 deg)
    for rect, (r, deg) in zip(sc.obstacles, [(6.6, 140.0), (3.75, 60.0)]):
        centre = np.array([r * math.cos(math.radians(deg)), r * math.sin(math.radians(deg))])
        np.testing.assert_allclose((rect[:2] + rect[2:]) / 2, centre, atol=1e-3)  # file rounds to 1 mm
        np.testing.assert_allclose(rect[2:] - rect[:2], 0.6, atol=1e-9)


def test_start_heading_is_read_in_degrees():
    sc = scenario_from_dict(base())
    assert sc.starts[1] == (-0.2, 5.1, math.radians(10.0))


# ----------------------------------------------------------------------------- translate / permute


offsets = st.tuples(st.floats(-1e3, 1e3, allow_nan=False), st.floats(-1e3, 1e3, allow_nan=False))


@given(offsets)
@example((0.0, 0.0))
@example((1e3, -1e3))
def test_translating_moves_every_position_and_nothing_else(off):
    sc = scenario_from_dict(base())
    tr = translate_scenario(sc, off)
    o = np.array(off)
    np.testing.assert_allclose(tr.paths[0].params["center"], sc.paths[0].params["center"] + o)
    for i in (1, 2):
        for key in ("start", "end"):
            np.testing.assert_allclose(tr.paths[i].params[key], sc.paths[i].params[key] + o)
        assert tr.paths[i].params["duration"] == sc.paths[i].params["duration"]
    assert tr.paths[0].params["radius"] == sc.paths[0].params["radius"]
    np.testing.assert_allclose(tr.obstacles, sc.obstacles + np.tile(o, 2))
    assert tr.starts[0] is None and tr.starts[1] == pytest.approx((sc.starts[1][0] + off[0], sc.starts[1][1] + off[1], sc.starts[1][2]))
    assert (tr.controller, tr.network, tr.outages) == (sc.controller, sc.network, sc.outages)
    back = translate_scenario(tr, -o)
    np.testing.assert_allclose(back.obstacles, sc.obstacles, atol=1e-9)


@given(st.permutations(range(3)))
@example([0, 1, 2])
def test_permuting_reorders_robots_gains_and_outages(order):
    data = base()
    data["fixed"] = {"alpha": [-1.0, -2.0, -3.0], "k": [[0, -0.1, -0.2], [-1.0, 0, -1.2], [-2.0, -2.1, 0]]}
    sc = scenario_from_dict(data)
    pm = permute_scenario(sc, order)
    for new, old in enumerate(order):
        assert pm.paths[new] == sc.paths[old] and pm.starts[new] == sc.starts[old]
        assert pm.fixed_alpha[new] == sc.fixed_alpha[old]
        for new2, old2 in enumerate(order):
            assert pm.fixed_k[new, new2] == sc.fixed_k[old, old2]
    # the outage of old robot 1 belongs to whichever new robot is old robot 1
    assert pm.outages == ((order.index(1), 0.2, 0.4),)
    inverse = [order.index(i) for i in range(3)]
    again = permute_scenario(pm, inverse)
    assert again.paths == sc.paths and again.outages == sc.outages
    np.testing.assert_array_equal(again.fixed_k, sc.fixed_k)


@pytest.mark.parametrize("order", [[0, 1], [0, 0, 1], [0, 1, 3], [1, 2, 3]])
def test_permute_refuses_a_non_permutation(order):
    sc = scenario_from_dict(base())
    with pytest.raises(ScenarioError, match=r"order: expected a permutation of 0\.\.2"):
        permute_scenario(sc, order)


def test_validation_does_not_mutate_the_input():
    data = base()
    snapshot = copy.deepcopy(data)
    scenario_from_dict(data)
    assert data == snapshot


@pytest.mark.parametrize("section, old, new", [("controller", "sampling", "controller.delta"),
                                               ("network", "delay_ca_bound", "network.tau_ca_bar"),
                                               ("controller", "horizon", "mpc.horizon")])
def test_renamed_key_gets_an_error_that_names_the_new_key(section, old, new):
    data = base()
    data[section][old] = 0.01
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    msg = str(info.value)
    assert msg.startswith(f"{section}.{old}") and f"expected {new} instead" in msg


def test_format_reference_in_the_repository_is_generated_from_the_declarations():
    """``validation/scenarios/README.md`` is what ``format_reference()`` generates (``python -m validation.scenario_doc``)."""
    from validation.scenario_doc import format_reference

    doc = PAPER.parent / "README.md"
    assert doc.read_text() == format_reference()


def test_format_reference_lists_every_declared_key_with_its_default():
    from dataclasses import fields

    from reference.options import describe
    from reference.scenario_sections import SECTIONS
    from validation.scenario_doc import format_reference

    text = format_reference()
    for name, cls in SECTIONS.items():
        for row, f in zip(describe(cls), fields(cls)):
            assert f"| `{row.key}` |" in text, (name, row.key)
        assert f"## `[{name}]`" in text
    assert "| `lambda` | `-10` | 1/s |" in text  # the file key, not the field name


@given(st.sampled_from(sorted(k for k in ("delta", "q_weight", "rc1", "rc2"))), st.floats(0.01, 10.0))
def test_every_controller_key_round_trips_through_the_parser(key, value):
    data = base()
    data["controller"][key] = value
    sc = scenario_from_dict(data)
    assert getattr(sc.controller, key) == value
