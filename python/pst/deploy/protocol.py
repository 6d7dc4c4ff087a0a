"""The wire both ends share: the port, the size limits, the request's fields, the error reply
and the encoding of a reply (docs/DEPLOY.md)."""

from __future__ import annotations

import json
from typing import Any

DEFAULT_PORT = 5555
MAX_REQUEST_BYTES = 1 << 20
"""The largest message (ZeroMQ frame) `serve` reads and `RemotePolicy` sends or reads: 1 MiB.
An `act` of an SE(3) layout with a thousand entities is about 160 kB. ZeroMQ closes the
connection of a peer that announces a larger frame before reading it (`ZMQ_MAXMSGSIZE`): that
client gets no reply, and the server's memory and other clients are untouched."""
MAX_ERROR_CHARS = 1000
"""An error reply's message is cut to this many characters: it never echoes a request back."""
MAX_CLIENT_CHARS = 64
"""The longest `client` id a request may carry."""
MAX_TIMEOUT_S = (2**31 - 1) / 1e3
"""ZeroMQ's longest socket timeout: 2**31 - 1 ms, 24.8 days."""
_OPS = ("info", "reset", "act")
_FIELDS = ("op", "observation", "client", "seq")


def _error_reply(err: BaseException) -> dict[str, Any]:
    message = str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"
    if len(message) > MAX_ERROR_CHARS:
        message = f"{message[:MAX_ERROR_CHARS]}... ({len(message) - MAX_ERROR_CHARS} more characters)"
    return {"ok": False, "error": message, "type": "ValueError" if isinstance(err, ValueError) else "error"}


def _encode(message: dict[str, Any]) -> bytes:
    return json.dumps(message, allow_nan=False).encode()
