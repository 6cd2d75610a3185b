"""`merit studies list|show|export|delete`: the studies on a server, through its REST API."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from app.commands import DEFAULT_SERVER, Subcommands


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


def add_parsers(sub: Subcommands) -> None:
    """Adds `studies` to the `merit` command's subparsers."""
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
