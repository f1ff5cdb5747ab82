"""Service pieces without a server: settings, problem items, configuration checks."""

from __future__ import annotations

from pathlib import Path

import pytest

from api.service import core
from api.service.problems import item, problem_item
from api.service.settings import ServiceSettings, is_loopback, parse_module_list
from tests.service_doubles import golden_plan, paper_start
from topology.errors import InputError
from topology.problems import Problem


@pytest.mark.parametrize("host", ["127.0.0.1", "127.3.2.1", "::1", "[::1]", "localhost"])
def test_loopback_hosts(host: str) -> None:
    assert is_loopback(host)
    ServiceSettings(host=host).check()


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.4", "::", "example.org"])
def test_beyond_loopback_needs_a_token(host: str) -> None:
    assert not is_loopback(host)
    with pytest.raises(InputError, match="refusing to listen beyond loopback without a token"):
        ServiceSettings(host=host).check()
    ServiceSettings(host=host, token="s3cret-token").check()


def test_settings_reject_bad_values() -> None:
    with pytest.raises(InputError, match="--port"):
        ServiceSettings(port=70000).check()
    with pytest.raises(InputError, match="at least 8"):
        ServiceSettings(token="short").check()
    with pytest.raises(InputError, match="both simulated and hardware"):
        ServiceSettings(sim_modules=("m1",), hardware={"m1": "/dev/ttyACM0"}).check()
    assert ServiceSettings(db_path=Path("x.db")).with_(port=0).port == 0


def test_module_lists() -> None:
    assert parse_module_list("m1, m2,m3") == ("m1", "m2", "m3")
    with pytest.raises(InputError, match="item 2"):
        parse_module_list("m1,,m3")
    with pytest.raises(InputError, match="named twice: m1"):
        parse_module_list("m1,m2,m1")


def test_problem_item_locations() -> None:
    it = item(["start", "modules", 2, "slg_deg", 0], "too small")
    assert it.pointer == "#/start/modules/2/slg_deg/0"
    assert it.path == "$.start.modules[2].slg_deg[0]"
    odd = item(["a/b", "x~y", "with space"], "x")
    assert odd.pointer == "#/a~1b/x~0y/with space"
    assert odd.path == '$["a/b"]["x~y"]["with space"]'
    assert item([], "whole").pointer == "#" and item([], "whole").path == "$"


def test_a_core_problem_becomes_an_item_at_its_place() -> None:
    record = Problem(("connections", 3, "b"), "unknown module 'ghost'", "unknown_module")
    it = problem_item(record, ("goal",))
    assert (it.pointer, it.path, it.code) == (
        "#/goal/connections/3/b",
        "$.goal.connections[3].b",
        "unknown_module",
    )
    assert it.detail == "unknown module 'ghost'"


def test_configuration_check_lists_every_problem_with_its_place() -> None:
    doc = paper_start()
    doc["connections"].append(
        {
            "a": {"module": "M_P", "connector": "C"},
            "b": {"module": "ghost", "connector": "A"},
            "deflection_deg": 45,
        }
    )
    check = core.check_configuration(doc)
    assert not check.valid
    by_code = {e.code: e for e in check.errors}
    assert by_code["unknown_module"].pointer == "#/connections/4/b"
    assert by_code["connector_reused"].pointer == "#/connections/4/a"
    assert by_code["bad_deflection"].path == "$.connections[4].deflection_deg"


def test_configuration_format_errors_have_places() -> None:
    doc = paper_start()
    doc["modules"][1]["slg_deg"] = [90.0] * 5
    doc["connections"][0]["b"]["connector"] = "E"
    check = core.check_configuration(doc)
    assert not check.valid and check.configuration is None
    pointers = {e.pointer for e in check.errors}
    assert "#/modules/1/slg_deg" in pointers
    assert "#/connections/0/b/connector" in pointers
    bad_version = core.check_configuration({**paper_start(), "version": 9})
    assert bad_version.errors[0].pointer == "#/version"
    assert core.check_configuration([1, 2]).errors[0].pointer == "#"


def test_valid_configuration_has_a_key() -> None:
    check = core.check_configuration(paper_start())
    assert check.valid and check.key is not None and check.key.startswith("t1-")


def test_journal_changes_follow_the_golden_transition() -> None:
    plan = golden_plan()
    step = plan["steps"][0]
    entries = [
        {"event": "connected", **step["connect"]},
        {"event": "released", **step["release"]},
    ]
    after = core.apply_changes(plan["start"], entries)
    assert core.topology_differences(after, plan["goal"]) == []
    assert core.topology_differences(plan["start"], plan["goal"]) != []


def test_topology_differences_name_the_connection() -> None:
    start = paper_start()
    moved = paper_start()
    moved["connections"][2]["deflection_deg"] = 90
    [diff] = core.topology_differences(start, moved)
    assert "M_P.A - M_R.A" in diff.detail and diff.pointer == "#/start/connections/2/deflection_deg"


def test_a_plan_request_can_ask_for_the_first_plan_found() -> None:
    from api.service.schemas import PlanRequest, plan_options

    request = PlanRequest(start="cfg_a", goal="cfg_b", shorten=False, reverse=False)
    options = plan_options(request.model_dump(exclude={"start", "goal"}))
    assert options.shorten is False and options.reverse is False
    # a request stored before the options existed plans as the library does
    stored = plan_options({"seed": 1})
    assert stored.shorten is True and stored.reverse is True


def test_one_set_of_plan_defaults() -> None:
    """The library's PlanOptions, ``modur plan`` and POST /plans plan alike by default."""
    from api.cli.main import build_parser
    from api.service.schemas import PlanRequest, joint_states, plan_options
    from planner import PlanOptions

    library = PlanOptions()
    request = PlanRequest(start="cfg_a", goal="cfg_b")
    options = request.model_dump(exclude={"start", "goal"})
    options["time_limit_s"] = ServiceSettings().default_time_limit_s
    assert plan_options(options) == library
    args = build_parser().parse_args(["plan", "s.json", "g.json", "-o", "p.json"])
    given = [args.planner, args.ompl_planner, args.time_limit, args.seed, args.max_expansions]
    given += [args.shorten, args.weight, args.heuristic]
    assert given == [None] * 8  # nothing of its own: PlanOptions' defaults
    # every spelling of "all goal modules" and of "none" means the same
    for spelling in (None, "all", ["*"], ["M_C", "*"]):
        assert joint_states(spelling) == ("*",)
    assert joint_states("none") == joint_states([]) == ()
