"""Reading the JSON files pincal wrote (reports, sidecars): any failure is one ``InputError`` naming the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pincal.exceptions import InputError

#: Reports and sidecars larger than this are refused before parsing [bytes].
MAX_JSON_BYTES = 50_000_000


def read_json_file(path: Path, what: str) -> Any:
    """Parse a JSON file pincal wrote; any failure is one ``InputError`` naming the file.

    Refuses what is not a regular file (a FIFO, a device), files over :data:`MAX_JSON_BYTES`,
    invalid UTF-8 or JSON, ``NaN``/``Infinity`` literals and nesting deep enough to exhaust the stack.
    """
    try:
        if not path.is_file():
            raise InputError(f"{path}: no such {what} file")
        if path.stat().st_size > MAX_JSON_BYTES:
            raise InputError(f"{path}: {path.stat().st_size} bytes, larger than any {what} pincal writes")
        text = path.read_text(encoding="utf-8")
        return json.loads(text, parse_constant=_reject_constant)
    except InputError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not a JSON {what} ({exc})") from exc
    except RecursionError:
        raise InputError(f"{path}: not a JSON {what} (nested too deeply)") from None


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number pincal writes")
