"""Plumbing for mutants: speak the interface protocol by forwarding to the bundled model.

A mutant is the bundled local model with one deliberate fault. ``run(on_request,
on_response)`` starts the bundled model (``python -m crystalbox interface``, or the
command in ``CRYSTALBOX_MUTANT_BASE``), forwards every request line after
``on_request(req) -> (list of requests to send, state)``, and writes
``on_response(req, state, answers) -> response`` for each. A reader thread keeps the
bundled model's pipeline full, so batching still works through the wrapper.
"""
from __future__ import annotations

import json
import os
import queue
import shlex
import subprocess
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def base_command() -> list[str]:
    cmd = os.environ.get("CRYSTALBOX_MUTANT_BASE")
    return shlex.split(cmd) if cmd else [sys.executable, "-m", "crystalbox", "interface"]


def run(on_request, on_response):
    child = subprocess.Popen(base_command(), stdin=subprocess.PIPE, stdout=subprocess.PIPE, cwd=str(ROOT))
    pending: queue.Queue = queue.Queue()

    def feed():
        for line in sys.stdin:
            try:
                req = json.loads(line)
                if not isinstance(req, dict):
                    raise ValueError
                sends, state = on_request(req)
            except ValueError:  # not JSON: let the bundled model answer it
                req, sends, state = None, None, None
            if sends is None:
                child.stdin.write(line.encode() if line.endswith("\n") else (line + "\n").encode())
                pending.put((req, state, 1, True))
            else:
                for s in sends:
                    child.stdin.write((json.dumps(s) + "\n").encode())
                pending.put((req, state, len(sends), False))
            child.stdin.flush()
        child.stdin.close()
        pending.put(None)

    threading.Thread(target=feed, daemon=True).start()
    out = sys.stdout
    while True:
        item = pending.get()
        if item is None:
            break
        req, state, count, passthrough = item
        answers = [child.stdout.readline() for _ in range(count)]
        if any(not a for a in answers):
            sys.exit(1)
        if passthrough:
            out.write(answers[0].decode())
        else:
            resp = on_response(req, state, [json.loads(a) for a in answers])
            out.write(json.dumps(resp) + "\n")
        out.flush()
    child.wait()


def scale_wave(w: dict, f: float) -> None:
    """Multiply a wave's power (and Stokes vector) by f."""
    w["power"] = w["power"] * f
    if "stokes" in w:
        w["stokes"] = [x * f for x in w["stokes"]]
