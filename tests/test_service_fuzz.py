"""Fuzz the HTTP service against its own OpenAPI document (schemathesis), on loopback.

Bounded: at most `EXAMPLES` generated requests per operation, each answered within the
service's limits (solves of at most 2 s, 5,000 samples); no answer may be a 500 (a 503 is the
stated time limit) or break the schema the document states (status codes, content types, bodies).
The server requires keys (--require-keys, as beyond loopback): fuzzed with a key, then
without one (an eighth of the examples: every /v1 answer is then a 401, in the document).
"""

import os
import time

import pytest

schemathesis = pytest.importorskip("schemathesis")
pytest.importorskip("fastapi")

from helpers import running_server  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis import checks  # noqa: E402

EXAMPLES = int(os.environ.get("TOLDESIGN_FUZZ_EXAMPLES", "30"))
LIMITS = {"--max-samples": 5000, "--solve-seconds": 2, "--max-jobs": 50, "--job-seconds": 5,
          "--max-body-bytes": 200_000}
# not schemathesis' not_a_server_error, which fails any 5xx: a 503 is the time limit, stated
# in the document; a 500 (an internal error) is what must never come
CHECKS = [checks.status_code_conformance, checks.content_type_conformance,
          checks.response_schema_conformance]


@pytest.mark.slow
def test_no_500_and_no_answer_outside_the_schema(tmp_path):
    from toldesign.app.service.store import Store

    env = {"TOLDESIGN_NO_COMPILE": "1"}  # random robots: the CasADi VM, no C compiler runs
    store = f"sqlite:///{tmp_path / 'store.sqlite3'}"
    kept = Store(store)
    kept.migrate()
    key = kept.add_key("fuzz")
    kept.close()
    with running_server(tmp_path / "server.log", LIMITS, env, args=["--require-keys"],
                        store=store) as (client, _):
        base = str(client.base_url)
        schema = schemathesis.openapi.from_url(f"{base}/openapi.json")
        counts: dict[str, int] = {}
        start = time.monotonic()
        valid = client.get("/v1/problems/planar2r",
                           headers={"Authorization": f"Bearer {key}"}).json()

        study = {"problem": valid, "axes": [{"path": "envelopes[0].radius",
                                             "values": ["0.5 mm", "1 mm"]}]}

        def fuzzer(op, what="a valid body", headers=None, examples=EXAMPLES, **fixed):
            label = f"{op.method.upper()} {op.path}" + (f" ({what})" if fixed else "") + (
                "" if headers else " (no key)")

            @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
                      suppress_health_check=list(HealthCheck))
            @given(case=op.as_strategy(**fixed))
            def fuzz(case):
                counts[label] = counts.get(label, 0) + 1
                response = case.call(base_url=base, timeout=30, headers=headers)
                assert response.status_code != 500, response.text
                if headers is None and op.path.startswith("/v1/"):
                    assert response.status_code == 401, response.text
                case.validate_response(response, checks=CHECKS)

            return fuzz

        with_key = {"Authorization": f"Bearer {key}"}
        for operation in schema.get_all_operations():
            op = operation.ok()
            fuzzer(op, headers=with_key)()
            fuzzer(op, examples=max(1, EXAMPLES // 8))()
            if op.method.upper() == "POST":  # the options fuzzed on a problem that is valid
                fuzzer(op, headers=with_key, body=valid, media_type="application/json")()
            if op.path == "/v1/jobs":  # and on a valid study
                fuzzer(op, "a valid study", headers=with_key, body=study,
                       media_type="application/json")()
        elapsed = time.monotonic() - start
        print(f"\nfuzzed {sum(counts.values())} cases over {len(counts)} operations in "
              f"{elapsed:.1f} s: {counts}")
        assert len(counts) >= 32 and sum(counts.values()) >= 10 * min(EXAMPLES, 5)
        assert client.get("/healthz").status_code == 200
