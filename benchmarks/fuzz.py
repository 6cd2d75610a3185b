"""`merit bench fuzz`: schemathesis against the server's own OpenAPI document, every operation.

For each operation and each generation mode (positive: bodies the schema allows; negative: bodies
it forbids) hypothesis draws `--examples` requests, twice: once with generated path parameters
(mostly unknown studies and trials), once aimed at a study that exists, with told, failed and
pending trials (fixed hyperparameters, so hundreds of asks stay quick), so the requests reach the
deep code, and once aimed at a study at the allowed extremes (bounds of ±1e15 and of a span of
1e-90, rewards of ±1e300 and 5e-324 told). Each answer goes through schemathesis' checks (no
5xx, status code, content type and body conforming to the schema, negative data rejected). The
app runs in this process over a fresh SQLite file (or `--db URL`), the same app `merit serve`
runs, with a token. Writes results/fuzz.json and results/fuzz.png.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from benchmarks._common import save_figure

MODES = ("positive", "negative")
STUDY = "fz"
# A second study aimed at, at the edges of what is allowed: bounds of ±1e15 and of a span of
# 1e-90, rewards of ±1e300 and 5e-324 told (such values once poisoned a study for good).
EXTREME = "fx"
TARGETS = {"study": STUDY, "extreme": EXTREME}  # target: the study it aims at
# The server runs with a token, so the auth checks (a wrong token must get a 401) mean something.
TOKEN = "fuzz-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
# Left out because it contradicts the contract, not the code: a valid body on an unknown study
# is rightly a 404 and a point outside a study's bounds a 422; the schema cannot say which
# names and values exist.
EXCLUDED_CHECKS = ("positive_data_acceptance",)
# Fixed hyperparameters and a short mode search for the study the requests aim at: hundreds of
# asks pile up pending trials there, and with fitted ones each ask took seconds on 2 cores.
FAST_SETTINGS = {"preset": "quick"}


@dataclass
class OperationReport:
    """What one operation was sent and how it answered."""

    operation: str
    mode: str
    target: str
    examples: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    failure: str | None = None
    note: str | None = None


@dataclass
class FuzzReport:
    """A whole run: settings, per-operation counts and failures."""

    seed: int
    examples_per_operation: int
    database: str
    seconds: float = 0.0
    operations: list[OperationReport] = field(default_factory=list)

    @property
    def total_examples(self) -> int:
        """Gives how many requests were sent."""
        return sum(o.examples for o in self.operations)

    @property
    def failures(self) -> list[OperationReport]:
        """Gives the operations where a check failed."""
        return [o for o in self.operations if o.failure is not None]

    def statuses(self) -> dict[str, int]:
        """Gives how often each status was answered over the run."""
        total: Counter[str] = Counter()
        for o in self.operations:
            total.update(o.statuses)
        return dict(sorted(total.items()))

    def to_dict(self) -> dict[str, Any]:
        """Gives the JSON form of the report."""
        out = asdict(self)
        out["total_examples"] = self.total_examples
        out["statuses"] = self.statuses()
        out["failures"] = len(self.failures)
        return out


def seed_study(client: Any) -> None:
    """Creates study `fz` with its first trial complete, the second failed and the third
    pending (through the API; trial ids are the server's, 1, 2 and 3 on an empty one)."""
    parameters = [{"name": "x", "low": 0.0, "high": 1.0}, {"name": "y", "low": -2.0, "high": 2.0}]
    body = {"name": STUDY, "parameters": parameters, "settings": FAST_SETTINGS}
    client.post("/v1/studies", json=body, headers=AUTH).raise_for_status()
    ids = []
    for _ in range(3):
        asked = client.post(f"/v1/studies/{STUDY}/ask", json={}, headers=AUTH)
        ids.append(asked.raise_for_status().json()["trial_id"])
    trials = f"/v1/studies/{STUDY}/trials"
    client.post(f"{trials}/{ids[0]}/tell", json={"reward": 0.5}, headers=AUTH).raise_for_status()
    client.post(f"{trials}/{ids[1]}/fail", json={}, headers=AUTH).raise_for_status()


def seed_extreme_study(client: Any) -> None:
    """Creates study `fx` at the allowed extremes, with told trials of extreme rewards."""
    parameters = [
        {"name": "x", "low": -1e15, "high": 1e15},
        {"name": "y", "low": 0.0, "high": 1e-90},
    ]
    body = {"name": EXTREME, "parameters": parameters, "settings": FAST_SETTINGS}
    client.post("/v1/studies", json=body, headers=AUTH).raise_for_status()
    for reward in (1e300, -1e300, 5e-324, 0.0):
        asked = client.post(f"/v1/studies/{EXTREME}/ask", json={}, headers=AUTH)
        asked.raise_for_status()
        url = f"/v1/studies/{EXTREME}/trials/{asked.json()['trial_id']}/tell"
        client.post(url, json={"reward": reward}, headers=AUTH).raise_for_status()
    client.post(f"/v1/studies/{EXTREME}/ask", json={}, headers=AUTH).raise_for_status()


def _seed(client: Any, target: str) -> None:
    """Creates the study a target aims at."""
    (seed_extreme_study if target == "extreme" else seed_study)(client)


def build_app(db_url: str) -> Any:
    """Gives the Merit app (token `TOKEN`) over an upgraded database, GP work in this process."""
    from app.db import upgrade_database
    from app.main import create_app
    from app.settings import ServerSettings

    upgrade_database(db_url)
    options: dict[str, Any] = {"db": db_url, "token": TOKEN}
    if "model_process" in ServerSettings.model_fields:
        options["model_process"] = False
    return create_app(ServerSettings(**options))


def fuzz_operation(
    operation: Any, mode: str, target: str, examples: int, seed: int
) -> OperationReport:
    """Gives the report of one operation fuzzed in one mode, against one kind of target."""
    import hypothesis
    from hypothesis import HealthCheck
    from hypothesis.errors import Unsatisfiable
    from schemathesis import GenerationMode

    report = OperationReport(operation.label, mode, target)
    fixed: dict[str, Any] = {}
    if target in TARGETS and "{name}" in operation.path:
        fixed = {"name": TARGETS[target]}
    strategy = operation.as_strategy(
        generation_mode=GenerationMode(mode), path_parameters=fixed or None
    )

    @hypothesis.seed(seed)
    @hypothesis.settings(
        max_examples=examples,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
        phases=[hypothesis.Phase.generate, hypothesis.Phase.shrink],
    )
    @hypothesis.given(case=strategy)
    def run(case: Any) -> None:
        if mode == "negative" and _valid_as_sent(case):
            hypothesis.reject()
        response = case.call(headers=AUTH)
        report.examples += 1
        code = str(response.status_code)
        report.statuses[code] = report.statuses.get(code, 0) + 1
        case.validate_response(response, headers=AUTH, excluded_checks=_excluded())

    try:
        run()
    except Unsatisfiable:
        report.note = "no request of this mode exists (the operation takes no input)"
    except (Exception, BaseExceptionGroup) as error:
        report.failure = f"{type(error).__name__}: {error}"[:4000]
    return report


def _valid_as_sent(case: Any) -> bool:
    """Whether a negative case reaches the server as a valid request, so that its 200 is no
    failure: its only invalid part is the Authorization header, which every request here
    replaces by the right token (tests/reliability/test_auth.py sends the wrong ones), or a
    query parameter whose value is null, which the HTTP client does not send at all."""
    if any(v is None for v in (case.query or {}).values()):
        return True
    components = getattr(getattr(case, "meta", None), "components", None) or {}
    negative = [
        str(getattr(where, "value", where))
        for where, info in components.items()
        if str(getattr(getattr(info, "mode", None), "value", "")) == "negative"
    ]
    return bool(negative) and all(where == "header" for where in negative)


def _excluded() -> list[Callable[..., Any]]:
    from schemathesis import checks

    return [getattr(checks, name) for name in EXCLUDED_CHECKS if hasattr(checks, name)]


def run_fuzz(
    db_url: str, examples: int, seed: int, progress: bool = True, modes: Sequence[str] = MODES
) -> FuzzReport:
    """Gives the report of fuzzing every operation of the app over the database."""
    import schemathesis
    from fastapi.testclient import TestClient
    from schemathesis.core.result import Ok
    from tqdm import tqdm

    app = build_app(db_url)
    report = FuzzReport(seed=seed, examples_per_operation=examples, database=db_url)
    started = time.monotonic()
    with TestClient(app) as client:
        seed_study(client)
        seed_extreme_study(client)
        schema = schemathesis.openapi.from_asgi("/openapi.json", app)
        operations = [r.ok() for r in schema.get_all_operations() if isinstance(r, Ok)]
        # Aimed at the seeded study only where a path names a study.
        plan = [
            (o, m, t)
            for o in operations
            for m in modes
            for t in (("generated", *TARGETS) if "{name}" in o.path else ("generated",))
        ]
        # Deleting a seeded study would leave the operations after it facing a 404: deletes
        # go last, and the study is seeded again after each of them.
        plan.sort(key=lambda step: step[0].method.upper() == "DELETE")
        for operation, mode, target in tqdm(plan, desc="fuzz", unit="op", disable=not progress):
            report.operations.append(fuzz_operation(operation, mode, target, examples, seed))
            if operation.method.upper() == "DELETE":
                for kind, name in TARGETS.items():
                    if client.get(f"/v1/studies/{name}", headers=AUTH).status_code == 404:
                        _seed(client, kind)
    report.seconds = time.monotonic() - started
    return report


def _plot(report: FuzzReport, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = sorted({o.operation for o in report.operations})
    classes = ["2xx", "4xx", "5xx"]
    counts = {c: [0] * len(labels) for c in classes}
    for o in report.operations:
        for code, n in o.statuses.items():
            counts[f"{code[0]}xx"][labels.index(o.operation)] += n
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(labels) + 1.5))
    left = [0] * len(labels)
    for c, colour in zip(classes, ("tab:green", "tab:orange", "tab:red"), strict=True):
        ax.barh(labels, counts[c], left=left, color=colour, label=c)
        left = [a + b for a, b in zip(left, counts[c], strict=True)]
    ax.set_xlabel("requests sent")
    ax.set_title(
        f"schemathesis: {report.total_examples} requests, {len(report.failures)} failed checks "
        f"(seed {report.seed})"
    )
    ax.legend()
    save_figure(fig, path)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """Gives the benchmark's options."""
    parser = argparse.ArgumentParser(
        prog="merit bench fuzz",
        description=__doc__.split("\n\n")[0] + " " + " ".join(__doc__.split("\n\n")[1].split()),
    )
    parser.add_argument(
        "--examples",
        type=int,
        default=500,
        help="hypothesis examples per operation, mode and target (default: %(default)s)",
    )
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed (default: 0)")
    parser.add_argument("--db", default=None, help="database URL (default: a fresh SQLite file)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="results folder")
    return parser.parse_args(argv)


def main(argv: Sequence[str]) -> int:
    """Runs the fuzzer; gives 0 when every check held, 1 otherwise."""
    args = parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        db_url = args.db or f"sqlite:///{Path(folder) / 'fuzz.db'}"
        report = run_fuzz(db_url, args.examples, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fuzz.json").write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    _plot(report, args.out / "fuzz.png")
    print(
        f"fuzz: seed {report.seed}, {report.examples_per_operation} examples per operation, "
        f"mode and target; {len(report.operations)} runs, {report.total_examples} requests in "
        f"{report.seconds:.0f} s; statuses {report.statuses()}; "
        f"{len(report.failures)} failed checks"
    )
    for failed in report.failures:
        print(f"FAILED {failed.operation} [{failed.mode}, {failed.target}]: {failed.failure}")
    print(f"wrote {args.out / 'fuzz.json'} and {args.out / 'fuzz.png'}")
    return 1 if report.failures else 0
