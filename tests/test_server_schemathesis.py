"""Property-based API tests: schemathesis generates requests from the OpenAPI document.

Every operation is exercised with schema-valid and schema-violating requests (the coverage
phase contributes its schema-valid boundary cases; its exhaustive negative cases take too
long for the suite and the fuzzing phase generates negative ones too). Checked: no 5xx
ever, status codes and content types are the documented ones, JSON bodies match their
response schemas, and schema-violating requests are refused.

Not checked: "schema-valid requests are accepted". A graph can satisfy the JSON Schema and
still be refused (a link to a missing node, a cycle, the server's size and work limits),
which the schema cannot express.

Width and height are mapped into 1..16 (schema-violating values are left alone) so that
the generated graphs reach evaluation instead of all hitting the size limit.
"""

from __future__ import annotations

import tempfile

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server import Settings, create_app

LIMITS = dict(warmup=False, max_side=16, max_pixels=16 * 16, max_nodes=24, max_depth=16,
              max_octaves=8, max_image_bytes=64 << 10, max_image_pixels=256 * 256,
              max_work=16 * 16 * 400, timeout_s=20.0, max_body_bytes=256 << 10)
# schemathesis's in-process client sends Host "testserver", which the service refuses by
# default as a non-loopback name (server/access.py): allowed here explicitly
# a workspace of its own, so the file API (/api/files) is exercised, not only its 404
app = create_app(Settings(**LIMITS, allow_hosts=("testserver",),
                          workspace=tempfile.mkdtemp(prefix="texgraph-schemathesis-")))
schema = schemathesis.openapi.from_asgi("/openapi.json", app)
schema.config.phases.coverage.generation.update(modes=["positive"])

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance,
          response_schema_conformance, response_headers_conformance, negative_data_rejection]


def small(case) -> None:
    if isinstance(case.body, dict):
        for key in ("width", "height", "size"):
            v = case.body.get(key, 256)
            if type(v) is int and 1 <= v <= 16384:
                case.body[key] = 1 + v % 16


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
def test_api_conforms_and_never_fails(case):
    small(case)
    case.call_and_validate(checks=CHECKS)
