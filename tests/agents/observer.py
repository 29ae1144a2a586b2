"""A Zenoh observer written from docs/protocols/agents.md alone: it imports nothing of gcs.

Usage: python observer.py ENDPOINT SECONDS — prints one JSON summary of what it saw, after
the schedule's last tick or SECONDS, whichever comes first.
"""

import json
import struct
import sys
import threading
import time

import zenoh

HEADER = struct.Struct("<4sBBHidH")


def decode(data: bytes) -> dict:
    magic, version, kind, robot, k, t, count = HEADER.unpack_from(data)
    assert magic == b"GCSA" and version == 1, (magic, version)
    at, fields = HEADER.size, {}
    for _ in range(count):
        n = data[at]
        name = data[at + 1 : at + 1 + n].decode("ascii")
        at += 1 + n
        ndim = data[at]
        shape = struct.unpack_from(f"<{ndim}I", data, at + 1)
        at += 1 + 4 * ndim
        size = 1
        for d in shape:
            size *= d
        values = struct.unpack_from(f"<{size}d", data, at)
        at += 8 * size
        fields[name] = {"shape": list(shape), "values": list(values)}
    assert at == len(data), "bytes after the last field"
    return {"kind": kind, "robot": robot, "k": k, "t": t, "fields": fields}


def main() -> None:
    endpoint, seconds = sys.argv[1], float(sys.argv[2])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    session = zenoh.open(conf)
    lock = threading.Lock()
    seen: dict[str, dict] = {}
    done = threading.Event()

    def on_sample(sample) -> None:
        p = decode(sample.payload.to_bytes())
        key = str(sample.key_expr)
        parts = key.split("/")
        generic = "/".join(["gcs", "<run>", *("<N>" if c.isdigit() else c for c in parts[2:])])
        with lock:
            entry = seen.setdefault(generic, {"count": 0, "kinds": set(), "last": None})
            entry["count"] += 1
            entry["kinds"].add(p["kind"])
            entry["last"] = p
        if generic.endswith("/schedule") and p["fields"]["last"]["values"] == [1.0]:
            done.set()

    sub = session.declare_subscriber("gcs/**", on_sample)
    done.wait(seconds)
    time.sleep(0.5)  # the last tick's messages
    sub.undeclare()
    session.close()
    with lock:
        out = {k: {**v, "kinds": sorted(v["kinds"])} for k, v in seen.items()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
