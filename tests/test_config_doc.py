"""docs/config.md is generated from the configuration's dataclasses and must be current."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("config_doc", ROOT / "scripts" / "config_doc.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_config_reference_is_current():
    doc = _script()
    assert (ROOT / "docs" / "config.md").read_text() == doc.render(), \
        "docs/config.md is stale: run python scripts/config_doc.py"


def test_every_field_has_a_meaning():
    from ecas_mj.config import field_docs

    rows = field_docs()
    assert len(rows) > 200 and len({r[0] for r in rows}) == len(rows)
    missing = [name for name, _, _, note in rows if not note]
    assert not missing, f"fields without a comment (its unit and one line of meaning): {missing}"
