#!/usr/bin/env python3
"""A UDP fault proxy for MAVLink links: sits between a client (e.g. `fieldpilot bridge`) and
a server (e.g. `fieldpilot sim`'s onboard port) and, per datagram and per direction, drops,
duplicates, reorders (holds one back until the next) or delays it, from a seeded RNG.

    python3 tools/faultproxy.py --to 127.0.0.1:14580 --loss 0.05 --seed 1
    fieldpilot bridge --autopilot udpout://127.0.0.1:<printed port>

It prints `faultproxy: listening on 127.0.0.1:PORT` when ready and counts what it did on exit
(SIGINT/SIGTERM).
"""
import argparse
import heapq
import random
import select
import signal
import socket
import sys
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--to", required=True, help="server address IP:PORT")
    ap.add_argument("--listen", default="127.0.0.1:0", help="where the client sends (default ephemeral)")
    ap.add_argument("--loss", type=float, default=0.0)
    ap.add_argument("--dup", type=float, default=0.0)
    ap.add_argument("--reorder", type=float, default=0.0)
    ap.add_argument("--delay-ms", type=float, default=0.0, help="added to every datagram")
    ap.add_argument("--burst", type=int, default=1, help="a loss drops this many datagrams in a row")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    host, port = a.to.rsplit(":", 1)
    server = (host, int(port))
    lhost, lport = a.listen.rsplit(":", 1)
    front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    front.bind((lhost, int(lport)))
    back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    back.bind(("127.0.0.1", 0))
    rng = random.Random(a.seed)
    client = None
    held = {"up": None, "down": None}
    burst = {"up": 0, "down": 0}
    queue = []  # (release time, seq, socket, data, address)
    seq = 0
    stats = {"forwarded": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
    running = [True]

    def stop(*_):
        running[0] = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f"faultproxy: listening on {front.getsockname()[0]}:{front.getsockname()[1]}", flush=True)

    def emit(direction, sock, data, addr):
        nonlocal seq
        if burst[direction] > 0:
            burst[direction] -= 1
            stats["dropped"] += 1
            return
        if rng.random() < a.loss:
            burst[direction] = a.burst - 1
            stats["dropped"] += 1
            return
        copies = 2 if rng.random() < a.dup else 1
        stats["duplicated"] += copies - 1
        for _ in range(copies):
            if held[direction] is None and rng.random() < a.reorder:
                held[direction] = (sock, data, addr)
                stats["reordered"] += 1
                continue
            seq += 1
            heapq.heappush(queue, (time.monotonic() + a.delay_ms / 1000.0, seq, sock, data, addr))
            if held[direction] is not None:
                s, d, ad = held[direction]
                held[direction] = None
                seq += 1
                heapq.heappush(queue, (time.monotonic() + a.delay_ms / 1000.0, seq, s, d, ad))

    while running[0]:
        timeout = max(0.0, queue[0][0] - time.monotonic()) if queue else 0.2
        try:
            r, _, _ = select.select([front, back], [], [], min(timeout, 0.2))
        except (InterruptedError, OSError):
            continue
        for s in r:
            try:
                data, addr = s.recvfrom(65536)
            except OSError:
                continue
            if s is front:
                client = addr
                emit("up", back, data, server)
            elif client is not None:
                emit("down", front, data, client)
        now = time.monotonic()
        while queue and queue[0][0] <= now:
            _, _, sock, data, addr = heapq.heappop(queue)
            try:
                sock.sendto(data, addr)
                stats["forwarded"] += 1
            except OSError:
                pass
    print("faultproxy: " + ", ".join(f"{k} {v}" for k, v in stats.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
