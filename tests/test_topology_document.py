"""The configuration file format: parsing, errors with JSON paths, the JSON Schema."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

import pytest

from topology.document import (
    ConfigurationDocument,
    configuration_json_schema,
    document_from_data,
    dump_document,
    parse_document,
)
from topology.errors import ConfigurationFormatError, InputError

SLG = [109.5, 109.5, 109.5, 109.5, 109.5, 109.5]


def two_modules() -> dict[str, Any]:
    return {
        "format": "modur-configuration",
        "version": 1,
        "name": "pair",
        "docks": [{"id": "base", "position_mm": [0, 0, 0]}],
        "modules": [
            {"id": "m1", "address": "/dev/ttyACM0", "slg_deg": SLG},
            {"id": "m2", "slg_deg": SLG},
        ],
        "connections": [
            {"a": {"dock": "base"}, "b": {"module": "m1", "connector": "D"}, "deflection_deg": 0},
            {
                "a": {"module": "m1", "connector": "A"},
                "b": {"module": "m2", "connector": "D"},
                "deflection_deg": 90,
                "locked": False,
            },
        ],
    }


def test_parse_reads_every_field() -> None:
    doc = parse_document(json.dumps(two_modules()))
    assert doc.name == "pair"
    assert doc.docks[0].z_axis == [0.0, 0.0, 1.0]  # default: a dock on the base plane
    assert doc.modules[0].address == "/dev/ttyACM0"
    assert doc.modules[1].address is None
    assert doc.connections[1].deflection_deg == 90
    assert doc.connections[1].locked is False
    assert doc.connections[0].locked is True  # locked unless said otherwise


def test_dump_then_parse_is_identity_and_keeps_whole_degrees() -> None:
    doc = parse_document(json.dumps(two_modules()))
    text = dump_document(doc)
    assert parse_document(text) == doc
    assert '"deflection_deg": 90,' in text  # written as 90, not 90.0


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d["modules"][1].update(slg_deg=SLG[:5]), "$.modules[1].slg_deg"),
        (lambda d: d["connections"][1]["b"].update(connector="E"), "$.connections[1].b.connector"),
        (lambda d: d["connections"][0]["a"].update(extra=1), "$.connections[0].a.extra"),
        (lambda d: d["docks"][0].pop("position_mm"), "$.docks[0].position_mm"),
        (lambda d: d["modules"][0].update(id="m 1"), "$.modules[0].id"),
        (lambda d: d["modules"][0].update(slg_deg=[*SLG[:5], "NaN"]), "$.modules[0].slg_deg[5]"),
        (lambda d: d.update(version=2), "unsupported configuration version 2"),
        (lambda d: d.update(format="other"), "$.format"),
        (lambda d: d.pop("version"), "$.version"),
    ],
)
def test_shape_errors_name_the_json_path(mutate: Any, expected: str) -> None:
    data = two_modules()
    mutate(data)
    with pytest.raises(
        ConfigurationFormatError, match=expected.replace("[", r"\[").replace("$", r"\$")
    ):
        document_from_data(data)


def test_all_shape_errors_are_reported_at_once() -> None:
    data = two_modules()
    data["modules"][0]["slg_deg"] = [1, 2]
    data["connections"][1]["deflection_deg"] = "ninety"
    with pytest.raises(ConfigurationFormatError) as info:
        document_from_data(data)
    assert "$.modules[0].slg_deg" in str(info.value)
    assert "$.connections[1].deflection_deg" in str(info.value)


def test_bad_json_is_an_input_error_with_line_and_column() -> None:
    with pytest.raises(InputError, match="line 2 column"):
        parse_document('{"format":\n ]')
    with pytest.raises(ConfigurationFormatError, match="JSON object"):
        parse_document("[1, 2]")


def test_committed_json_schema_is_current() -> None:
    committed = json.loads(
        resources.files("topology").joinpath("configuration.schema.json").read_text()
    )
    assert committed == configuration_json_schema(), (
        "regenerate with: python -c 'import json, topology.document as d; "
        "print(json.dumps(d.configuration_json_schema(), indent=2))' "
        "> topology/configuration.schema.json"
    )


def test_json_schema_describes_the_format() -> None:
    schema = configuration_json_schema()
    assert set(schema["required"]) == {"format", "version"}
    module = schema["$defs"]["ModuleSpec"]
    assert module["required"] == ["id"]  # slg_deg may be left out: a topology-only module
    six = module["properties"]["slg_deg"]["anyOf"][0]
    assert six["minItems"] == six["maxItems"] == 6
    items = schema["properties"]["modules"]["items"]["anyOf"]
    assert items[0] == {"$ref": "#/$defs/ModuleSpec"} and items[1]["type"] == "string"
    ends = schema["$defs"]["ConnectionSpec"]["properties"]["a"]
    assert len(ends["oneOf"]) == 2  # a module's connector, or a dock
    assert ConfigurationDocument.model_validate(two_modules()).version == 1
