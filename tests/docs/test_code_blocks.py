"""Every code block of the README and docs/ runs (or, for `shell` blocks, parses).

The conventions are in tests/docs/_blocks.py: ``python`` and ``bash`` blocks run, in page
order, against one real `merit serve` on a free port and a temporary SQLite file; ``shell``
blocks are shown, not run, and their ``merit`` and ``make`` commands are checked.
"""

from __future__ import annotations

import importlib
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.conftest import ServerProcess
from tests.docs._blocks import REPO, RUN, SHOWN, Block, all_blocks

BLOCKS = all_blocks()
RUNNABLE = [b for b in BLOCKS if b.language in RUN]
SHOWN_BLOCKS = [b for b in BLOCKS if b.language == SHOWN]
BLOCK_TIMEOUT_S = 300


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    """One real `merit serve` for every block, on a fresh SQLite file."""
    folder = tmp_path_factory.mktemp("docs-server")
    process = ServerProcess(f"sqlite:///{folder / 'merit.db'}", cwd=folder)
    yield process.start()
    process.stop()


def _pointed_at(code: str, server: ServerProcess) -> str:
    address = f"127.0.0.1:{server.port}"
    return code.replace("127.0.0.1:8000", address).replace("localhost:8000", address)


def test_the_pages_have_blocks_to_run():
    # The collector finds the README's tour: were it to find nothing, every test below would
    # pass vacuously.
    readme = [b for b in RUNNABLE if b.path == "README.md"]
    assert {b.language for b in readme} == {"python", "bash"}
    assert len(RUNNABLE) >= 10


@pytest.mark.slow
@pytest.mark.parametrize("block", RUNNABLE, ids=[b.id for b in RUNNABLE])
def test_block_runs(block: Block, server: ServerProcess, tmp_path: Path) -> None:
    code = _pointed_at(block.code, server)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MERIT_")}
    env["MERIT_SERVER"] = server.url
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    if block.language == "python":
        command = [sys.executable, "-c", code]
    else:
        command = ["bash", "-euo", "pipefail", "-c", code]
    done = subprocess.run(
        command,
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT_S,
    )
    assert done.returncode == 0, (
        f"{block.id} ({block.language}) exited with {done.returncode}\n--- code\n{code}\n"
        f"--- stdout\n{done.stdout[-3000:]}\n--- stderr\n{done.stderr[-3000:]}"
    )


def _commands(code: str) -> list[list[str]]:
    """Gives the commands of a shell block: continuation lines joined, comments dropped, split
    at `&&`, `;` and `&`, leading VAR=value assignments removed."""
    text = re.sub(r"\\\n", " ", code)
    commands = []
    for line in text.splitlines():
        tokens = shlex.split(line, comments=True)
        current: list[str] = []
        for token in [*tokens, ";"]:
            if token in ("&&", ";", "&", "||"):
                while current and re.match(r"^[A-Z_][A-Z0-9_]*=", current[0]):
                    current.pop(0)
                if current:
                    commands.append(current)
                current = []
            elif token.endswith(("&", ";")) and len(token) > 1:
                current.append(token[:-1])
                tokens.append(";")
            else:
                current.append(token)
    return commands


def _check_bench(name: str, argv: list[str]) -> None:
    from app.cli import BENCHMARKS

    module = importlib.import_module(BENCHMARKS[name])
    for attribute in ("build_parser", "_parser"):
        if hasattr(module, attribute):
            getattr(module, attribute)().parse_args(argv)
            return
    if hasattr(module, "parse_args"):
        module.parse_args(argv)


def _make_targets() -> set[str]:
    text = (REPO / "Makefile").read_text()
    return set(re.findall(r"^([A-Za-z][\w-]*):", text, flags=re.MULTILINE))


def _problems(block: Block) -> list[str]:
    """Gives what is wrong with a shown block's merit and make commands (nothing: [])."""
    from app.cli import build_parser

    problems = []
    for command in _commands(block.code):
        program = Path(command[0]).name
        if program == "merit":
            try:
                args = build_parser().parse_args(command[1:])
                if args.command == "bench":
                    _check_bench(args.name, args.bench_args)
            except SystemExit as error:  # argparse: 0 after --help, 2 for a bad command line
                if error.code not in (0, None):
                    problems.append(f"`{shlex.join(command)}` does not parse")
        elif program == "make":
            missing = [t for t in command[1:] if "=" not in t and t not in _make_targets()]
            if missing:
                problems.append(f"no make target {missing}")
        elif command[0] not in ("docker", "python3", ".") and program != "pip":
            problems.append(f"`{shlex.join(command)}` is neither merit, make, docker nor a venv")
    if not _commands(block.code):
        problems.append("no command: make it `text` (output)")
    return problems


@pytest.mark.parametrize("block", SHOWN_BLOCKS, ids=[b.id for b in SHOWN_BLOCKS])
def test_shown_commands_parse(block: Block) -> None:
    assert not _problems(block), f"{block.id}: {_problems(block)}"


def test_a_wrong_shown_command_is_caught() -> None:
    code = "merit serve --no-such-flag\nmake no-such-target\n"
    code += "merit bench replay --problem branin --seed x\n"
    problems = _problems(Block("x.md", 1, SHOWN, code))
    assert len(problems) == 3, problems
