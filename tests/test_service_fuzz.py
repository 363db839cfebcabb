"""An OpenAPI fuzz run of the /v1 service with schemathesis: for every documented operation, generated requests
(valid and invalid bodies, path parameters, the token) never get a 500, and every answer matches the schema the
service publishes (status code documented, body valid against its response model).

The memory is a small SQLite file that the fuzzing also writes to (scenes created, replaced, deleted; objects added,
updated, removed). Hypothesis runs a bounded number of examples per operation (``FRAME_FUZZ_EXAMPLES``, default 30),
derandomized so a run is repeatable.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("schemathesis")
pytest.importorskip("hypothesis")

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance, status_code_conformance
from tests._fixtures import random_probe_set

from frame_retrieval.memory.db import create_store
from frame_retrieval.memory.model import ObjectNode, Room, Scene
from frame_retrieval.queries import get_decomposer
from frame_retrieval.service import ServiceLimits, create_app

D = 6
ATTRS = ["cat_table", "cat_chair", "mat_wood", "mat_metal", "super_seating_furniture"]
TOKEN = "fuzz-token"
EXAMPLES = int(os.environ.get("FRAME_FUZZ_EXAMPLES", "30"))


@pytest.fixture(scope="module")
def fuzz_app(tmp_path_factory: pytest.TempPathFactory) -> Any:
    root = tmp_path_factory.mktemp("fuzz")
    random_probe_set(ATTRS, D).save(root / "probes")
    rng = np.random.default_rng(0)
    store = create_store(root / "memory.db")
    for k in range(2):
        store.save(Scene(
            scene_id=f"house_00{k}",
            objects=[ObjectNode(object_id=f"o{i}", asset_id="a", category="Table", room="r0") for i in range(5)],
            arrays={"visual": rng.normal(size=(5, D)).astype(np.float32)}, rooms=[Room("r0", "kitchen")],
        ))
    store.close()
    app = create_app(root / "memory.db", root / "probes", token=TOKEN,
                     service_limits=ServiceLimits(llm_per_minute=1e9, llm_burst=10**9))
    # an "LLM" that answers as the lexicon does: the llm paths run without an endpoint (else 503, by design)
    app.state.service._decomposers["llm"] = get_decomposer("lexicon")
    return app


@pytest.fixture(scope="module")
def api_schema(fuzz_app: Any) -> Any:
    return schemathesis.openapi.from_asgi("/openapi.json", fuzz_app)


def test_no_server_error_and_no_schema_violation(api_schema: Any) -> None:
    from hypothesis import given

    checks = [not_a_server_error, status_code_conformance, response_schema_conformance]
    failures: list[str] = []
    n_ops = 0
    for result in api_schema.get_all_operations():
        operation = result.ok()
        n_ops += 1

        @given(case=operation.as_strategy())
        @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                  suppress_health_check=list(HealthCheck))
        def fuzz(case: Any) -> None:
            case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"}, checks=checks)

        try:
            fuzz()
        except Exception as e:  # every operation is fuzzed; all failures are reported together
            failures.append(f"{operation.label}: {type(e).__name__}: {str(e)[:1500]}")
    assert n_ops == 16
    assert not failures, "\n\n".join(failures)


def test_the_fuzzed_schema_covers_every_v1_operation(fuzz_app: Any) -> None:
    from fastapi.testclient import TestClient

    paths = TestClient(fuzz_app).get("/openapi.json").json()["paths"]
    ops = {(m.upper(), p) for p, item in paths.items() for m in item}
    from frame_retrieval.service.app import ENDPOINTS

    assert ops == set(ENDPOINTS)
