"""schemathesis against the server's own OpenAPI document, at a size that fits `make test`.

`merit bench fuzz --examples 500` is the long run; this one sends each operation 15 positive
and 15 negative examples, at generated paths and at a study that exists (about 540 requests).
"""

from __future__ import annotations

from pathlib import Path

from benchmarks.fuzz import run_fuzz

EXAMPLES = 15


def test_every_operation_answers_by_its_schema_and_never_5xx(tmp_path: Path) -> None:
    report = run_fuzz(f"sqlite:///{tmp_path / 'fuzz.db'}", EXAMPLES, seed=0, progress=False)
    failures = [f"{o.operation} [{o.mode}, {o.target}]: {o.failure}" for o in report.failures]
    assert failures == [], "\n\n".join(failures)
    statuses = report.statuses()
    assert not [code for code in statuses if code.startswith("5")], statuses
    # Every operation was reached, and the study target got past the 404s.
    labels = {o.operation for o in report.operations if o.examples}
    assert len(labels) == 14, labels
    assert statuses.get("200", 0) > 50 and statuses.get("422", 0) > 50, statuses
    print(f"schemathesis: {report.total_examples} requests, statuses {statuses}")
