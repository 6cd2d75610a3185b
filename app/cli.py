"""The `merit` command: one entry point whose subcommands import only what they need.

`merit serve` must not import mujoco and `merit worker` must not import SQLAlchemy, so every
handler imports its module inside the function that runs it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

DEFAULT_SERVER = "http://127.0.0.1:8000"
# Set by `merit demo` for its children: the pid of the demo, whose death ends them too.
PARENT_ENV = "MERIT_PARENT_PID"
PARENT_CHECK_S = 1.0
PARENT_GONE_GRACE_S = 10.0

BENCHMARKS = {
    "latency": "benchmarks.latency",
    "paper-1d": "benchmarks.paper_1d",
    "pd": "benchmarks.pd",
    "grasp": "benchmarks.grasp",
    "service": "benchmarks.service",
    "peers": "benchmarks.peers",
    "fuzz": "benchmarks.fuzz",
    "replay": "benchmarks.replay",
    "gym": "benchmarks.gym",
    "bbob": "benchmarks.bbob",
    "optuna": "benchmarks.via_optuna",
    "isolation": "benchmarks.isolation",
}


def _serve(args: argparse.Namespace) -> int:
    from app.serve import run

    return run(args)


def _db(args: argparse.Namespace) -> int:
    from sqlalchemy.exc import SQLAlchemyError

    from app.db import upgrade_database

    try:
        upgrade_database(args.db)
    except (SQLAlchemyError, ValueError) as error:
        print(f"merit db upgrade: cannot upgrade {args.db!r}: {error}", file=sys.stderr)
        return 2
    print(f"database at {args.db} is at the newest revision")
    return 0


def _worker(args: argparse.Namespace) -> int:
    from sim_worker.worker import run

    return run(args)


def _studies(args: argparse.Namespace) -> int:
    """`merit studies list|show|export|delete`: the studies on a server, through its REST API."""
    import json

    import httpx

    from app.client import MeritAPIError, MeritClient

    try:
        with MeritClient(args.server, token=args.token) as client:
            if args.action == "list":
                rows = client.studies()
                if not rows:
                    print(f"no study on {args.server}")
                for s in rows:
                    counts, best = s["counts"], s.get("best")
                    best_text = "-" if best is None else f"{best['reward']:.4g}"
                    print(
                        f"{s['name']}\t{counts['complete']} complete, {counts['pending']} pending, "
                        f"{counts['failed']} failed\tbest {best_text}"
                    )
                return 0
            if args.action == "show":
                study = client.get_study(args.name)
                if study["counts"]["complete"]:
                    study["recommendation"] = client.recommendation(args.name)
                print(json.dumps(study, indent=2))
                return 0
            if args.action == "export":
                if args.format == "csv":
                    text = client.trials_csv(args.name)
                else:
                    text = json.dumps(client.trials(args.name), indent=2) + "\n"
                if args.out is None:
                    sys.stdout.write(text)
                else:
                    Path(args.out).write_text(text)
                    print(f"wrote the trials of {args.name!r} to {args.out}", file=sys.stderr)
                return 0
            # delete
            study = client.get_study(args.name)
            if not args.yes:
                total = sum(study["counts"].values())
                answer = input(
                    f"delete study {args.name!r} and its {total} trials for good? "
                    "type its name to confirm: "
                )
                if answer.strip() != args.name:
                    print("not deleted", file=sys.stderr)
                    return 1
            client.delete_study(args.name)
            print(f"deleted study {args.name!r}", file=sys.stderr)
            return 0
    except MeritAPIError as error:
        print(f"merit studies {args.action}: {error}", file=sys.stderr)
        return 1
    except httpx.HTTPError as error:  # the client's ServerUnreachableError is one
        print(f"cannot reach the server at {args.server} ({error})", file=sys.stderr)
        return 1


def _dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import run

    return run(args)


def _demo(args: argparse.Namespace) -> int:
    from app.demo import run

    return run(args)


def _bench(args: argparse.Namespace) -> int:
    import importlib

    module = importlib.import_module(BENCHMARKS[args.name])
    result: int = module.main(args.bench_args)
    return result


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="merit",
        description=(
            "Merit tunes a robot's parameters with few, safe trials: a Gaussian-process model "
            "of the return and the mode search of Kroemer & Peters (2011) over its upper "
            "confidence bound, served over HTTP to workers that run the episodes."
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    default_db = os.environ.get("MERIT_DB", "sqlite:///merit.db")
    db_help = (
        "database URL: sqlite:///FILE (WAL mode) or postgresql+psycopg://USER@HOST/DB "
        "(default: %(default)s, or MERIT_DB)"
    )
    serve = sub.add_parser(
        "serve",
        help="run the REST server (upgrades the database first)",
        description=(
            "Run Merit's REST API (docs at /docs) under uvicorn. The database is upgraded to the "
            "newest schema first; every told trial is committed before it is acknowledged."
        ),
    )
    serve.add_argument("--db", default=default_db, help=db_help)
    serve.add_argument(
        "--host",
        default=os.environ.get("MERIT_HOST", "127.0.0.1"),
        help="address to bind; 0.0.0.0 for every interface (default: %(default)s)",
    )
    serve.add_argument(
        "--port",
        type=int,
        default=int(os.environ.get("MERIT_PORT", "8000")),
        help="TCP port (default: %(default)s)",
    )
    serve.add_argument(
        "--token",
        default=None,
        help="require 'Authorization: Bearer TOKEN' on every endpoint but /v1/health (default: "
        "MERIT_TOKEN, which `ps` does not show, else none)",
    )
    serve.add_argument(
        "--workers",
        type=int,
        default=1,
        help="uvicorn worker processes; asks stay serialised across them (default: 1)",
    )
    serve.add_argument(
        "--lease-seconds",
        type=float,
        default=None,
        help="how long an asked trial stays pending without a heartbeat, in seconds, at most 1e8 "
        "(default: MERIT_LEASE_SECONDS, else 900)",
    )
    serve.add_argument(
        "--model-processes",
        type=int,
        default=None,
        help="model processes per server process (default: MERIT_MODEL_PROCESSES, else 2): a "
        "study whose settings make each ask cost seconds holds one, the others serve the "
        "other studies",
    )
    serve.add_argument(
        "--blas-threads",
        type=int,
        default=None,
        help="BLAS threads each study's optimizer computes on, 1 to 64 (default: "
        "MERIT_BLAS_THREADS, else 1): its matrices are small, and more threads mostly spin",
    )
    serve.add_argument(
        "--log-level",
        default="info",
        choices=["critical", "error", "warning", "info", "debug", "trace"],
        help="uvicorn's log level (default: %(default)s)",
    )
    serve.set_defaults(handler=_serve)

    db = sub.add_parser("db", help="database maintenance")
    db_sub = db.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    upgrade = db_sub.add_parser("upgrade", help="upgrade the schema to the newest revision")
    upgrade.add_argument("--db", default=default_db, help=db_help)
    upgrade.set_defaults(handler=_db)

    worker = sub.add_parser(
        "worker",
        help="run MuJoCo episodes for a study: ask, run, tell",
        description=(
            "Run the paper's robot tasks in MuJoCo against a Merit server: pd tunes the 8 PD "
            "gains of a 4-DoF arm (Sec. III-B), grasp the 6-D hand pose on a table-tennis "
            "paddle (Sec. III-C). Creates the study with the task's parameters, settings and "
            "initial points when it does not exist, then loops ask -> episode -> tell. Several "
            "workers may share a study. Ctrl-C fails the trial in hand and exits (code 130)."
        ),
    )
    worker.add_argument(
        "task",
        choices=["pd", "pd-log", "grasp"],
        help="which robot task to run (pd-log: the PD gains on a log scale)",
    )
    worker.add_argument(
        "--server",
        default=os.environ.get("MERIT_SERVER", DEFAULT_SERVER),
        help="base URL of `merit serve` (default: %(default)s, or $MERIT_SERVER)",
    )
    worker.add_argument("--study", default=None, help="study name (default: the task's name)")
    worker.add_argument(
        "--episodes",
        type=int,
        default=50,
        help="episodes this worker runs, initial ones included (default: %(default)s)",
    )
    worker.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seeds the initial points (when this worker creates the study) and every episode",
    )
    worker.add_argument(
        "--token", default=os.environ.get("MERIT_TOKEN"), help="the server's bearer token"
    )
    worker.add_argument(
        "--name", default=None, help="worker name stored with each trial (default: host-pid)"
    )
    worker.add_argument(
        "--render",
        default=None,
        metavar="DIR",
        help="save a PNG of the best episode in DIR (offscreen: MUJOCO_GL=egl, or osmesa)",
    )
    worker.add_argument(
        "--pace",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="wait this long after each tell, for people watching (default: %(default)s)",
    )
    worker.add_argument(
        "--quiet", action="store_true", help="no progress bar, only the final summary"
    )
    worker.add_argument(
        "--no-create",
        action="store_true",
        help="a missing study is an error instead of a new study (a campaign that must not "
        "fork on a misspelt name); without it, the first line says when a study was created",
    )
    worker.set_defaults(handler=_worker)

    studies = sub.add_parser(
        "studies",
        help="list, show, export or delete the studies on a server",
        description="The studies on a running `merit serve`, through its REST API.",
    )
    studies.add_argument(
        "--server",
        default=os.environ.get("MERIT_SERVER", DEFAULT_SERVER),
        help="base URL of `merit serve` (default: %(default)s, or $MERIT_SERVER)",
    )
    studies.add_argument(
        "--token", default=os.environ.get("MERIT_TOKEN"), help="the server's bearer token"
    )
    studies_sub = studies.add_subparsers(dest="action", required=True)
    studies_sub.add_parser("list", help="each study's name, counts and best reward")
    show = studies_sub.add_parser("show", help="one study as JSON, with its recommendation")
    show.add_argument("name")
    export = studies_sub.add_parser("export", help="a study's trials as CSV or JSON")
    export.add_argument("name")
    export.add_argument("--format", choices=["csv", "json"], default="csv")
    export.add_argument("--out", default=None, metavar="FILE", help="default: standard output")
    remove = studies_sub.add_parser(
        "delete", help="delete a study and its trials (asks you to type its name)"
    )
    remove.add_argument("name")
    remove.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    studies.set_defaults(handler=_studies)

    dash = sub.add_parser(
        "dashboard",
        help="serve the live viser dashboard",
        description=(
            "A viser page that reads the REST API about once a second: trial counts, best "
            "return, plots A-C of the paper's Fig. 4, a merit slice and the tried poses in 3D. "
            "It never touches the database; it keeps running while the server restarts."
        ),
    )
    dash.add_argument(
        "--server",
        default=os.environ.get("MERIT_SERVER", DEFAULT_SERVER),
        help="URL of `merit serve` (default: %(default)s)",
    )
    dash.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default: %(default)s, this machine)"
    )
    dash.add_argument(
        "--port", type=int, default=8080, help="page port, 0: any free (default: %(default)s)"
    )
    dash.add_argument(
        "--study",
        default=None,
        help="study a new tab shows first (default: the first; a tab opened on "
        "/?study=NAME shows NAME)",
    )
    dash.add_argument(
        "--token",
        default=os.environ.get("MERIT_TOKEN"),
        help="bearer token of the server (default: MERIT_TOKEN); the page's viewers must sign "
        "in with it too",
    )
    dash.add_argument(
        "--interval", type=float, default=1.0, help="seconds between polls (default: %(default)s)"
    )
    dash.add_argument(
        "--follow",
        action="store_true",
        help="show each study created after the page started, as soon as it appears",
    )
    dash.set_defaults(handler=_dashboard)

    demo = sub.add_parser(
        "demo",
        help="server + dashboard + a worker learning, until Ctrl-C",
        description=(
            "Start `merit serve` on a SQLite file, `merit dashboard` and a MuJoCo worker as "
            "child processes and print the URLs. By default the worker runs an endless, paced "
            "campaign: a new study with a fresh seed after each --episodes-per-study; with "
            "--episodes N it runs one study of N episodes and the server and dashboard stay "
            "up. Each run starts a new study (TASK-1, TASK-2, ...) unless --study is given. "
            "The server's access log goes to --server-log; Ctrl-C stops everything."
        ),
    )
    demo.add_argument(
        "--task",
        choices=["pd", "grasp", "both"],
        default="pd",
        help="which worker(s) to run (default: %(default)s)",
    )
    demo.add_argument(
        "--db", default="sqlite:///merit-demo.db", help="database URL (default: %(default)s)"
    )
    demo.add_argument("--port", type=int, default=8000, help="server port (default: %(default)s)")
    demo.add_argument(
        "--dashboard-port", type=int, default=8080, help="dashboard port (default: %(default)s)"
    )
    demo.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="run one study of this many episodes per worker, then stop the workers "
        "(default: endless, a new study every --episodes-per-study)",
    )
    demo.add_argument(
        "--episodes-per-study",
        type=int,
        default=130,
        help="episodes of each study of the endless campaign (default: %(default)s)",
    )
    demo.add_argument(
        "--pace",
        type=float,
        default=1.5,
        metavar="SECONDS",
        help="the worker waits this long after each episode (default: %(default)s)",
    )
    demo.add_argument(
        "--study", default=None, help="study name (default: TASK-K, a new one per run)"
    )
    demo.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the first study, the next ones count up (default: a random one)",
    )
    demo.add_argument(
        "--remind",
        type=float,
        default=60.0,
        metavar="SECONDS",
        help="print the URLs and the progress this often (default: %(default)s)",
    )
    demo.add_argument(
        "--server-log",
        default="merit-demo-server.log",
        help="file for the server's output and access log (default: %(default)s)",
    )
    demo.set_defaults(handler=_demo)

    bench = sub.add_parser(
        "bench",
        help="run a benchmark and write results/",
        description=(
            "Benchmarks: " + ", ".join(BENCHMARKS) + ". `merit bench NAME --help` for each."
        ),
    )
    bench.add_argument("name", choices=sorted(BENCHMARKS))
    bench.add_argument("bench_args", nargs=argparse.REMAINDER, help="the benchmark's own options")
    bench.set_defaults(handler=_bench)
    return parser


def _follow_parent() -> None:
    """Ends this process once the `merit demo` that started it is gone (a SIGKILLed demo
    cannot stop its children): SIGTERM to itself, so each part stops as on Ctrl-C, then an
    exit if that did not end it."""
    text = os.environ.get(PARENT_ENV, "")
    if not text.isdigit() or os.getppid() != int(text):
        return  # not started by a demo, or that demo is not our parent
    parent = int(text)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_S)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(PARENT_GONE_GRACE_S)
        os._exit(1)

    threading.Thread(target=watch, name="merit-follow-parent", daemon=True).start()


def main(argv: Sequence[str] | None = None) -> int:
    _follow_parent()
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
