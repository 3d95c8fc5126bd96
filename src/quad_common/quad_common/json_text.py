"""JSON text of reports and summaries, with numpy scalars and arrays as plain numbers."""
from __future__ import annotations

import json
from typing import Any

import numpy as np


def dumps_json(document: Any, indent: int | None = None) -> str:
    """JSON text of a report; numpy scalars and arrays become plain numbers and lists."""
    def plain(value: Any) -> Any:
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
        raise TypeError(f'cannot write {type(value).__name__} as JSON')
    return json.dumps(document, indent=indent, default=plain)
