"""Knowledge-module files: ``artifacts/knowledge-<key>.json`` = the NIW table, the compiled module
(P(action | concepts)) and a summary (concept combinations seen, coverage at the switch threshold)."""

from __future__ import annotations

import json
from pathlib import Path

from rlbnk.abstraction import NIWTable
from rlbnk.knowledge import KnowledgeModule
from suites.store.runs import atomic_write_bytes


def save_knowledge(path: Path, module: KnowledgeModule, table: NIWTable, summary: dict) -> None:
    data = {"niw": table.to_dict(), "module": module.to_dict(), "summary": summary}
    atomic_write_bytes(path, json.dumps(data, indent=1, sort_keys=True).encode())


class ArtifactError(Exception):
    """A shared artifact (knowledge module, ...) that is missing or cannot be read."""


def load_knowledge(path: str | Path) -> tuple[KnowledgeModule, NIWTable, dict]:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        return KnowledgeModule.from_dict(data["module"]), NIWTable.from_dict(data["niw"]), data["summary"]
    except FileNotFoundError:
        raise ArtifactError(f"{path}: file not found") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{path}: not a readable knowledge module ({type(exc).__name__}: {exc})") from None
