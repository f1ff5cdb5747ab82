"""A property-based run against the published OpenAPI schema: no request ever gets a
5xx, and every answer has a documented status, content type and shape.

Schemathesis generates the requests from the schema the service publishes (valid
ones and, for the negative mode, ones that break it), bounded per operation.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.generation import GenerationMode
from schemathesis.python.asgi import shutdown_lifespans
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from api.service import ServiceSettings, create_app
from tests.service_doubles import TRIVIAL_PLANNER

MAX_EXAMPLES = 12
CHECKS = [
    schemathesis.checks.not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    db: Path = tmp_path_factory.mktemp("fuzz") / "db.sqlite3"
    app = create_app(ServiceSettings(db_path=db, token="fuzz-token-123"), planner=TRIVIAL_PLANNER)
    yield schemathesis.openapi.from_asgi("/openapi.json", app)
    shutdown_lifespans()


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_no_request_gets_a_server_error(api_schema: Any, mode: GenerationMode) -> None:
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 16
    statuses: Counter[int] = Counter()
    fuzzed = 0
    for operation in operations:

        @given(operation.as_strategy(generation_mode=mode))
        @settings(
            max_examples=MAX_EXAMPLES,
            deadline=None,
            derandomize=True,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        def run(case: Any) -> None:
            statuses[case.call_and_validate(checks=CHECKS).status_code] += 1

        try:
            run()
        except Unsatisfiable:
            # no request breaks the schema of an operation without parameters or body
            assert mode == GenerationMode.NEGATIVE
            continue
        fuzzed += 1
    assert fuzzed >= (16 if mode == GenerationMode.POSITIVE else 8)
    assert not [code for code in statuses if code >= 500]
    assert any(200 <= code < 300 for code in statuses) or mode == GenerationMode.NEGATIVE
    assert any(400 <= code < 500 for code in statuses)
