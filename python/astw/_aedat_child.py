"""The ``aedat`` decoder in a process of its own (``python -m astw._aedat_child PATH``): it
aborts the process on some corrupt files (a panic in a destructor, which nothing can catch),
so astw runs it here and reads what it decodes from a pipe.

Protocol on stdout, little-endian: a JSON line of the event streams (id, width, height) or of
an error; then, per packet of the first event stream, its index among all packets (int64) and
its events' byte count (int64), then the events (``t`` int64, ``x`` int16, ``y`` int16, ``on``
bool, packed); an index of -1 then ends the stream, followed by a JSON line of an error or
``null``.
"""

from __future__ import annotations

import json
import struct
import sys

import numpy as np

PACKED = np.dtype([("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "?")])


def main(path: str) -> None:
    out = sys.stdout.buffer
    try:
        import aedat

        decoder = aedat.Decoder(path)
        streams = {i: s for i, s in decoder.id_to_stream().items() if s.get("type") == "events"}
        header = [{"id": i, "width": int(s["width"]), "height": int(s["height"])} for i, s in streams.items()]
    except Exception as error:  # noqa: BLE001  (reported to the parent, which names the file)
        out.write(json.dumps({"error": f"{type(error).__name__}: {error}"}).encode() + b"\n")
        return
    out.write(json.dumps({"streams": header}).encode() + b"\n")
    out.flush()
    failure, failing = None, 0
    if header:
        wanted = header[0]["id"]
        try:
            for index, packet in enumerate(decoder):
                failing = index + 1
                if packet.get("stream_id") != wanted or "events" not in packet:
                    continue
                events = np.asarray(packet["events"])
                packed = np.empty(len(events), PACKED)
                for name in ("t", "x", "y", "on"):
                    packed[name] = events[name]
                out.write(struct.pack("<qq", index, packed.nbytes) + packed.tobytes())
                failing = index + 1
        except Exception as error:  # noqa: BLE001
            failure = f"{type(error).__name__}: {error}"
            out.write(struct.pack("<qq", -2, failing))  # the packet it failed in
    out.write(struct.pack("<qq", -1, 0))
    out.write(json.dumps(failure).encode() + b"\n")
    out.flush()


if __name__ == "__main__":
    main(sys.argv[1])
