"""The README and the docs stay inside the repository: every link resolves to a file of it,
nothing refers to a folder beside it, and every file of results/ is referenced from the docs."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from tests.docs._blocks import REPO, pages

_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
LOCAL_HOSTS = {"127.0.0.1", "localhost"}
# One folder or a few files per benchmark (16 benchmarks; bbob also keeps COCO's cocopp figure).
RESULTS_FILES_MAX = 33
# The benchmarks' JSON keeps per-seed values and curves; figures are ~50-90 kB each.
RESULTS_BYTES_MAX = 3.5 * 1024 * 1024


def _links(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"^(```|~~~).*?^\1", "", text, flags=re.MULTILINE | re.DOTALL)  # code blocks
    text = re.sub(r"`[^`\n]*`", "", text)  # inline code
    return _LINK.findall(text)


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_link_stays_in_the_repository(page: Path) -> None:
    for target in _links(page):
        url = urlparse(target)
        if url.scheme:
            assert url.scheme in ("http", "https") and url.hostname in LOCAL_HOSTS, (
                f"{page.name}: {target} points outside the repository"
            )
            continue
        if not url.path:
            continue  # an anchor on the same page (mkdocs --strict checks those)
        resolved = (page.parent / unquote(url.path)).resolve()
        assert resolved.is_relative_to(REPO.resolve()), f"{page.name}: {target} leaves the repo"
        assert resolved.exists(), f"{page.name}: {target} does not exist"


def _tracked(*paths: str) -> list[str]:
    try:
        done = subprocess.run(
            ["git", "ls-files", "--", *paths], cwd=REPO, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files cannot be listed")
    return done.stdout.splitlines()


def test_nothing_refers_to_a_folder_beside_the_repository():
    offenders = []
    for name in _tracked("."):
        path = REPO / name
        if path.suffix in (".png", ".db") or not path.is_file() or name.startswith("results/"):
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        if "../shared" in text:
            offenders.append(name)
    offenders = [o for o in offenders if o != "tests/docs/test_links.py"]
    assert not offenders, f"references to ../shared in {offenders}"


def test_every_result_is_referenced_from_the_docs_and_results_stay_small():
    files = [f for f in _tracked("results") if not f.endswith(".gitignore")]
    text = "\n".join(p.read_text(encoding="utf-8") for p in pages())
    unreferenced = [f for f in files if f not in text]
    assert not unreferenced, f"results files no page refers to: {unreferenced}"
    size = sum((REPO / f).stat().st_size for f in files)
    assert len(files) <= RESULTS_FILES_MAX, f"{len(files)} files in results/"
    assert size <= RESULTS_BYTES_MAX, f"results/ holds {size / 1e6:.1f} MB"
