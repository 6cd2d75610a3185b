"""The reference pages say what the code does: the REST reference is the server's OpenAPI
document, and the settings reference names every setting with its default."""

from __future__ import annotations

import json
import re
from dataclasses import fields

from app.optimizer import PRESETS, Settings
from tests.docs._blocks import REPO

REST_PAGE = REPO / "docs" / "rest-reference.md"
SETTINGS_PAGE = REPO / "docs" / "settings.md"


def test_the_rest_reference_is_the_servers_openapi_document():
    from app.apidoc import openapi_document, render

    document = openapi_document()
    page = REST_PAGE.read_text(encoding="utf-8")
    assert page == render(document), (
        "docs/rest-reference.md is stale: run `python -m app.apidoc > docs/rest-reference.md`"
    )
    # And the render is complete: every operation, every status it answers, every schema.
    for path, item in document["paths"].items():
        for method, operation in item.items():
            heading = f"### `{method.upper()} {path}`"
            assert heading in page
            section = page.split(heading, 1)[1].split("\n### ", 1)[0]
            for status in operation["responses"]:
                assert re.search(rf"^\| {status} \|", section, re.MULTILINE), (method, path, status)
    for name in document["components"]["schemas"]:
        assert f"\n### {name}\n" in page


def _table_rows(text: str, header: str) -> dict[str, list[str]]:
    """Gives the rows of the Markdown table under `header`, by their first cell's `code`."""
    table = text.split(header, 1)[1].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        rows[cells[0].strip("`")] = cells
    return rows


def test_the_settings_reference_names_every_setting_with_its_default():
    page = SETTINGS_PAGE.read_text(encoding="utf-8")
    rows = _table_rows(page, "| key | default | bounds | meaning |")
    defaults = Settings().to_dict()
    assert set(rows) - {"lease_seconds"} == set(defaults), "settings.md and Settings disagree"
    for key, value in defaults.items():
        assert rows[key][1] == f"`{json.dumps(value)}`", (key, rows[key][1], value)
        assert rows[key][3], f"{key} has no meaning"


def _plain(text: str) -> str:
    """Gives a table cell as GET /v1/settings says it: links as their text, no backticks."""
    return re.sub(r"\[([^\]]+)\]\([^)]+\)", r"\1", text).replace("`", "")


def test_get_v1_settings_says_what_the_settings_page_says():
    from app.settings_reference import SETTING_NOTES

    page = SETTINGS_PAGE.read_text(encoding="utf-8")
    rows = _table_rows(page, "| key | default | bounds | meaning |")
    lease = re.search(r"^\| `lease_seconds` \| (.+?) \| (.+?) \| (.+) \|$", page, re.MULTILINE)
    assert lease is not None, "settings.md lost its row of lease_seconds"
    rows["lease_seconds"] = ["lease_seconds", lease[1], lease[2], lease[3]]
    assert set(SETTING_NOTES) == set(rows)
    for key, (bounds, meaning) in SETTING_NOTES.items():
        assert (bounds, meaning) == (_plain(rows[key][2]), _plain(rows[key][3])), (
            f"app/settings_reference.py's note on {key!r} differs from docs/settings.md: "
            "copy the table's cells there"
        )


def test_the_settings_reference_gives_each_preset_and_what_it_sets():
    page = SETTINGS_PAGE.read_text(encoding="utf-8")
    rows = _table_rows(page, "| preset | what it is | values it sets |")
    assert set(rows) == set(PRESETS)
    base = Settings()
    for name, preset in PRESETS.items():
        changed = {
            f.name
            for f in fields(Settings)
            if f.name != "preset" and getattr(preset, f.name) != getattr(base, f.name)
        }
        named = set(re.findall(r"`(\w+): ", rows[name][2]))
        assert named == changed, (name, sorted(named ^ changed))
