"""The zenoh echo peer of ``hsoc bench perf``: the transport floor of the robot loop.

Run as ``python -m hsoc.bench.echo PORT``: for every message on ``bench/ping`` it publishes a
scan-sized and a SIP-sized message on ``bench/pong/*`` -- what a server sends per cycle, with no
simulation behind it. The loop's round trip minus this one is hsoc's own work.
"""

from __future__ import annotations

import sys

import zenoh

from hsoc.protocol.zconf import ZenohOptions, open_session

SCAN_BYTES = 2980  # an encoded 361-beam scan
SIP_BYTES = 190  # an encoded SIP


def main(port: int) -> None:
    session = open_session(ZenohOptions(listen=[f"tcp/127.0.0.1:{port}"], connect=[]))
    try:
        block = zenoh.CongestionControl.BLOCK
        scan = session.declare_publisher("bench/pong/scan", congestion_control=block)
        sip = session.declare_publisher("bench/pong/sip", congestion_control=block)
        pings = session.declare_subscriber("bench/ping", zenoh.handlers.FifoChannel(64))
        scan_payload, sip_payload = b"s" * SCAN_BYTES, b"p" * SIP_BYTES
        for sample in pings:
            if sample.payload.to_bytes() == b"quit":
                break
            scan.put(scan_payload)
            sip.put(sip_payload)
    finally:
        session.close()


if __name__ == "__main__":
    main(int(sys.argv[1]))
