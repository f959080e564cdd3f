"""Record/replay of language-model answers: one JSON file per request, named by the SHA-256 of the canonical
request (its JSON with sorted keys, no whitespace; the API key is never part of it).  A request whose file exists
is answered from it without the network, so a recorded run replays offline and gives the same decomposition."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any


def canonical(request: dict[str, Any]) -> str:
    return json.dumps(request, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def request_key(request: dict[str, Any]) -> str:
    """SHA-256 (hex) of the canonical request."""
    return hashlib.sha256(canonical(request).encode()).hexdigest()


class AnswerCache:
    """Answers by request key in ``folder`` (created on first write)."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path(key).read_text())
        except (OSError, ValueError):
            return None
        return data.get("answer") if isinstance(data, dict) else None

    def put(self, key: str, request: dict[str, Any], answer: dict[str, Any]) -> None:
        """Store atomically (a temporary file renamed), so a reader never sees half a file."""
        self.folder.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"request_sha256": key, "request": request, "answer": answer}, indent=1, sort_keys=True)
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, self.path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
