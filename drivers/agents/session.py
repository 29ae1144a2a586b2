"""Zenoh sessions for agents and the station: peer mode, explicit endpoints, no multicast.

Scouting by multicast is off so that a run stays on the endpoints it names (loopback by
default); every process either listens (the station) or connects (agents, observers).
"""

from __future__ import annotations

import json
import os

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def open_session(listen: list[str] | None = None, connect: list[str] | None = None):
    """A peer session listening on `listen` and connecting to `connect` (Zenoh endpoints
    such as ``tcp/127.0.0.1:7447``; ``tls/host:port`` with the TLS settings of a config
    file, see docs/protocols/agents.md). The file named by the environment variable
    ZENOH_CONFIG, when set, is the base configuration (TLS certificates, authentication)."""
    path = os.environ.get("ZENOH_CONFIG")
    conf = zenoh.Config.from_file(path) if path else zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return zenoh.open(conf)
