"""`merit worker`, `merit dashboard` and `merit demo`: the parts that run beside a server."""

from __future__ import annotations

import argparse
import os

from app.commands import DEFAULT_SERVER, Subcommands


def _worker(args: argparse.Namespace) -> int:
    from sim_worker.worker import run

    return run(args)


def _dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import run

    return run(args)


def _demo(args: argparse.Namespace) -> int:
    from app.demo import run

    return run(args)


def add_worker(sub: Subcommands) -> None:
    """Adds `worker` to the `merit` command's subparsers."""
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


def add_dashboard(sub: Subcommands) -> None:
    """Adds `dashboard` to the `merit` command's subparsers."""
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


def add_demo(sub: Subcommands) -> None:
    """Adds `demo` to the `merit` command's subparsers."""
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
