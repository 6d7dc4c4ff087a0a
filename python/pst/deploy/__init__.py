"""A trained policy in a robot's control loop: in process (`PolicyRunner`) or over a socket
(`pst serve`, `serve`, `RemotePolicy`).

`PolicyRunner` is the `Agent` of a checkpoint for one robot, called once per control step:
it keeps the last `T_X` observations (padding with the first one after `reset`, as training
windows and `pst.eval.rollout` do), runs the policy when its queue of actions is empty, queues
the `T_A,e` executed actions of the predicted chunk, and returns one world-frame action per
call. Step for step it takes the actions `pst.eval.rollout` takes on the same env; a call it
refuses changes nothing.

Over the wire (ZeroMQ REQ/REP, one UTF-8 JSON object per single-frame message of at most
`MAX_REQUEST_BYTES`; docs/DEPLOY.md) a request is one of::

    {"op": "info"}
    {"op": "reset"}
    {"op": "act", "observation": {"ee": [x, y, theta],
                                  "entities": {"block": [x, y, theta]},
                                  "targets": {"goal": [x, y]},
                                  "extras": {}}}

optionally numbered, ``"client": "<id>", "seq": n``: the server keeps each client's last
numbered reply and answers a repeated `seq` from it instead of acting twice. The reply is
``{"ok": true, ...}`` (`info`: the checkpoint's layout; `act`: ``"action": [...]`` and
``"latency_ms"``) or ``{"ok": false, "error": "...", "type": "ValueError"}``. The observation
is a dataset step's named form (docs/DATASETS.md). JSON floats are the shortest decimals that
parse back to the same float64, so a remote action is bit-identical to the in-process one.

The modules: `layout` (the observation check), `runner` (`PolicyRunner`, `Latency`),
`protocol` (the wire's limits and encoding), `server` (`serve`), `client` (`RemotePolicy`),
`curve` (CURVE keys).
"""

from pst.deploy.client import RemotePolicy
from pst.deploy.curve import create_curve_keys, curve_keys
from pst.deploy.layout import Layout, check_observation
from pst.deploy.protocol import (
    DEFAULT_PORT,
    MAX_CLIENT_CHARS,
    MAX_ERROR_CHARS,
    MAX_REQUEST_BYTES,
    MAX_TIMEOUT_S,
)
from pst.deploy.runner import LATENCY_WINDOW, Latency, PolicyRunner
from pst.deploy.server import MAX_ENVELOPE_FRAMES, POLL_MS, REPLY_CACHE_CLIENTS, serve

__all__ = [
    "DEFAULT_PORT",
    "LATENCY_WINDOW",
    "MAX_CLIENT_CHARS",
    "MAX_ENVELOPE_FRAMES",
    "MAX_ERROR_CHARS",
    "MAX_REQUEST_BYTES",
    "MAX_TIMEOUT_S",
    "POLL_MS",
    "REPLY_CACHE_CLIENTS",
    "Latency",
    "Layout",
    "PolicyRunner",
    "RemotePolicy",
    "check_observation",
    "create_curve_keys",
    "curve_keys",
    "serve",
]
