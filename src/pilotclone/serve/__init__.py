"""The pilot server: the learned pilot (or the expert) answering an external simulator's
frames over UDP, with its client library.

* :mod:`pilotclone.serve.wire`: the versioned binary wire format (``docs/wire-format.md``);
* :mod:`pilotclone.serve.server`: :class:`PilotServer` (sessions, timeouts, error replies);
* :mod:`pilotclone.serve.client`: :class:`PilotClient` (one session) and :class:`RemotePilot`
  (the pilot protocol over the server, for ``rollout``).
"""

from pilotclone.serve.client import (
    Command,
    NoReplyError,
    PilotClient,
    RemotePilot,
    ServerErrorReply,
)
from pilotclone.serve.server import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    PilotServer,
    PilotSpec,
    PortInUseError,
    ServerError,
    expert_spec,
    load_served_policy,
    policy_spec,
)
from pilotclone.serve.wire import VERSION, ErrorCode, MessageType, WireError

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "VERSION",
    "Command",
    "ErrorCode",
    "MessageType",
    "NoReplyError",
    "PilotClient",
    "PilotServer",
    "PilotSpec",
    "PortInUseError",
    "RemotePilot",
    "ServerError",
    "ServerErrorReply",
    "WireError",
    "expert_spec",
    "load_served_policy",
    "policy_spec",
]
