"""The `merit` subcommands, a module per group: each adds its parsers to the `merit` command and
imports what it runs inside the function that runs it, so that `merit serve` imports no mujoco
and `merit worker` no SQLAlchemy (`app.cli` puts them together, in the order `--help` lists).
"""

from __future__ import annotations

import argparse
from typing import TypeAlias

DEFAULT_SERVER = "http://127.0.0.1:8000"

# The `merit` command's subparsers, which each module's add_* functions add to.
Subcommands: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"
