"""Where `dirigent imitate` sends commands besides commands.jsonl: stdout and a ZeroMQ PUB socket.

Message schema (one JSON object per processed frame, the same as a line of commands.jsonl):

    {"type": "command", "frame": int, "time_s": float, "latency_ms": float, "dropped": int,
     "state": "following" | "holding" | "waiting", "event": str | null,
     "command": {joint name: value} | null,     # null only while waiting (nothing sent yet to hold)
     "raw": {joint name: value}, "signals": {"familiarity_distance": float, "spread_m": float}}

and, when the stream ends, {"type": "end", "summary": {...}} (summary.json's content). Joint values are
radians, hand motors in their motor units; `command` is inside the joint limits, rate limited and free of
self-collision. A robot driver subscribes with

    sock = zmq.Context().socket(zmq.SUB); sock.connect("tcp://127.0.0.1:5555")
    sock.setsockopt_string(zmq.SUBSCRIBE, ""); msg = json.loads(sock.recv())
"""

from __future__ import annotations

import json
import time
from typing import Any


class ZmqSink:
    """A PUB socket bound to `address`; waits `warmup_s` after binding so subscribers get the first message
    (ZeroMQ drops what is published before a subscription arrives)."""

    def __init__(self, address: str, warmup_s: float = 0.5) -> None:
        import zmq

        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.PUB)
        self._sock.setsockopt(zmq.LINGER, 2000)  # deliver what is queued on close
        try:
            self._sock.bind(address)
        except zmq.ZMQError as e:
            self._sock.close()
            raise ValueError(f"--zmq {address}: cannot bind ({e})") from None
        self.address = address
        self.sent = 0
        time.sleep(max(warmup_s, 0.0))

    def send(self, message: dict[str, Any]) -> None:
        self._sock.send_string(json.dumps(message))
        self.sent += 1

    def close(self) -> None:
        self._sock.close()
