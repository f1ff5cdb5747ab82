"""A property-based run against the published OpenAPI schema, on a real uvicorn server
(``python -m tests.service_server``): every built-in schemathesis check, for requests
that match the schema and for requests that break it.

Schemathesis generates the requests from the schema the service publishes, with a
fixed seed (``derandomize``) and a bounded number of examples per operation; the
default run stays well under a minute, ``--runslow`` runs a larger one.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.generation import GenerationMode

from tests.service_server import Server

TOKEN = "fuzz-token-12345"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
ROUTES = 16
# A request the schema allows may still be refused for what no schema says: an id
# nothing has (404), a state that does not allow it (409), a configuration whose
# structure or geometry is invalid (422, with every problem and its place).
CONFIG = schemathesis.Config.from_dict(
    {"checks": {"positive_data_acceptance": {"expected-statuses": ["2xx", "404", "409", "422"]}}}
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("fuzz")
    token = tmp / "token"
    token.write_text(TOKEN)
    token.chmod(0o600)
    running = Server(tmp / "db.sqlite3", "--token-file", str(token))
    yield running
    code, err = running.stop()
    assert code == 0 and "Traceback" not in err, err[-3000:]  # nothing crashed in a route


def _run(server: Server, mode: GenerationMode, examples: int) -> Counter[int]:
    schema = schemathesis.openapi.from_url(server.url + "/openapi.json", config=CONFIG)
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= ROUTES
    statuses: Counter[int] = Counter()
    fuzzed = 0
    for operation in operations:

        @given(operation.as_strategy(generation_mode=mode))
        @settings(
            max_examples=examples,
            deadline=None,
            derandomize=True,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        def run(case: Any) -> None:
            response = case.call_and_validate(base_url=server.url, headers=AUTH)
            statuses[response.status_code] += 1

        try:
            run()
        except Unsatisfiable:
            # no request breaks the schema of an operation without parameters or body
            assert mode == GenerationMode.NEGATIVE
            continue
        fuzzed += 1
    assert fuzzed >= (ROUTES if mode == GenerationMode.POSITIVE else 8)
    return statuses


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_every_check_holds_for_generated_requests(server: Server, mode: GenerationMode) -> None:
    statuses = _run(server, mode, examples=6)
    assert not [code for code in statuses if code >= 500]
    assert any(200 <= code < 300 for code in statuses) or mode == GenerationMode.NEGATIVE
    assert any(400 <= code < 500 for code in statuses)


@pytest.mark.slow
@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_every_check_holds_for_many_generated_requests(
    server: Server, mode: GenerationMode
) -> None:
    assert not [code for code in _run(server, mode, examples=150) if code >= 500]
