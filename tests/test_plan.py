"""The plan schema: placements, warps, JSON, and what a bad plan is told."""
import json

import numpy as np
import pytest

from core.plan import Placement, Plan, PlanError


def placement(start, end, **kw):
    base = dict(dance="a", mirrored=False, source_start=10.0, source_end=12.0)
    base.update(kw)
    return Placement(start, end, **base)


def test_uniform_warp_maps_span_ends_onto_source_ends():
    p = placement(2.0, 6.0)
    assert np.allclose(p.source_times([2.0, 4.0, 6.0]), [10.0, 11.0, 12.0])
    assert p.stretch_factor == pytest.approx(2.0)


def test_beat_warp_is_piecewise_linear_through_its_knots():
    p = placement(0.0, 3.0, warp={"kind": "beats", "target": [0.0, 1.0, 3.0], "source": [10.0, 11.5, 12.0]})
    assert np.allclose(p.source_times([0.5, 1.0, 2.0]), [10.75, 11.5, 11.75])


def test_json_round_trip_keeps_every_field_and_bars_for_bar_plans():
    plan = Plan("authoring", {"beta": 0.5},
                [placement(0.0, 2.0, segment="a:0", cost={"connect": 1.5}),
                 placement(2.0, 4.0, segment="a:1", pinned=True, blend_in=0.3)], 3.0, bar_based=True)
    data = json.loads(json.dumps(plan.to_json()))
    assert Plan.from_json(data) == plan
    assert [b["segment"] for b in data["bars"]] == ["a:0", "a:1"] and data["bars"][1]["pinned"]
    assert set(data["placements"][0]) == {"start", "end", "dance", "mirrored", "source_start", "source_end", "warp",
                                         "blend_in", "blend_out", "segment", "pinned", "cost", "join"}


def test_default_blends_correct_the_unpinned_side_of_each_seam():
    plan = Plan("m", {}, [placement(0, 2), placement(2, 4, pinned=True), placement(4, 6), placement(6, 8)], 0.0)
    b = plan.with_blends(0.3).placements
    assert (b[0].blend_out, b[1].blend_in, b[1].blend_out, b[2].blend_in, b[3].blend_in) == (0.3, 0.0, 0.0, 0.3, 0.3)


@pytest.mark.parametrize("change, message", [
    ({"start": 3.0}, "gap"), ({"start": 1.0}, "overlap"), ({"end": 1.0}, "end"),
    ({"source_end": 9.0}, "source_end"), ({"warp": {"kind": "spline"}}, "warp kind"),
    ({"warp": {"kind": "beats", "target": [2.0, 4.0], "source": [10.0]}}, "knot"),
    ({"blend_in": 5.0}, "blend_in"), ({"start": float("nan")}, "finite"), ({"dance": None}, None)])
def test_a_bad_placement_is_named_with_its_field(change, message):
    data = Plan("m", {}, [placement(0.0, 2.0), placement(2.0, 4.0)], 0.0).to_json()
    data["placements"][1].update(change)
    if change.get("dance", "") is None:
        del data["placements"][1]["dance"]
        message = "dance"
    with pytest.raises(PlanError, match="placement 1") as err:
        Plan.from_json(data)
    assert message in str(err.value)


def test_the_plan_reports_how_often_each_segment_is_used():
    plan = Plan("m", {}, [placement(0, 2, segment="a:1"), placement(2, 4, segment="a:2"),
                          placement(4, 6, segment="a:1"), placement(6, 8)], 0.0)
    assert plan.to_json()["segment_usage"] == {"a:1": 2, "a:2": 1}
