#!/usr/bin/env python3
"""Probe: can a second local process take over a running plant-link session?

Starts `recede plant serve`, runs `recede rt` against it, and 1 s into the
run sends one well-formed HELLO from another UDP port (wire format 1 or 2),
then counts the measurements streamed to that intruder for 0.5 s.

    python3 fuzz/probes/link_takeover.py BINARY [--wire 1|2] [--port P]

Prints: measurements the intruder received, `rt`'s exit code and last lines,
and the plant server's summary line. Loopback only; bounded in time.
"""
import argparse, os, random, socket, struct, subprocess, sys, time

ap = argparse.ArgumentParser()
ap.add_argument("binary")
ap.add_argument("--wire", type=int, default=2)
ap.add_argument("--port", type=int, default=47311)
ap.add_argument("--scenario", default="scenarios/heli-q1.toml")
a = ap.parse_args()
addr = ("127.0.0.1", a.port)

def hello(wire):
    if wire == 1:   # magic, version, kind, flags, seq, ack, ts, n, reserved
        return b"RCDL" + struct.pack("<BBHIIQHH", 1, 1, 0, 1, 0, 0, 0, 0)
    nonce = random.getrandbits(64) | 1
    return b"RCDL" + struct.pack("<BBHIIQQHH", 2, 1, 0, 1, 0, 0, nonce, 0, 0)

srv = subprocess.Popen([a.binary, "plant", "serve", "helicopter", "--bind",
                        f"127.0.0.1:{a.port}", "--once", "--idle-exit", "15"],
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
time.sleep(0.5)
rt = subprocess.Popen([a.binary, "rt", a.scenario, "--plant", f"127.0.0.1:{a.port}",
                       "--duration", "3"], stdout=subprocess.PIPE,
                      stderr=subprocess.STDOUT, text=True)
time.sleep(1.0)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
s.sendto(hello(a.wire), addr)
s.settimeout(0.05)
got = 0
t_end = time.time() + 0.5
while time.time() < t_end:
    try:
        s.recvfrom(2048)
        got += 1
    except socket.timeout:
        pass
try:
    rt_out, _ = rt.communicate(timeout=15)
except subprocess.TimeoutExpired:
    rt.kill(); rt_out, _ = rt.communicate()
try:
    srv_out, _ = srv.communicate(timeout=15)
except subprocess.TimeoutExpired:
    srv.kill(); srv_out, _ = srv.communicate()
print(f"intruder HELLO (wire {a.wire}) from port {s.getsockname()[1]}: "
      f"{got} measurement(s) streamed to the intruder in 0.5 s")
print(f"rt exit code {rt.returncode}:")
print("\n".join("  " + l for l in rt_out.strip().splitlines()[-4:]))
print("plant server:")
print("\n".join("  " + l for l in srv_out.strip().splitlines()[-1:]))
