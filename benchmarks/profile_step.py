"""Where the batched step's time goes, by compiled function: a ``perf`` profile that names numba's code.

Usage: python benchmarks/profile_step.py [--physics kinematic] [--batch 64] [--robots 20] [--seconds 10]
                                         [--top 25] [--keep DIR]

``perf record`` samples a process's instruction pointers, but numba's machine code lives in anonymous memory, so
its samples show up as bare addresses. This script steps ``swarm_relay_v0.vector_env(num_envs=--batch)`` with
random wheel commands (a new draw every 100 steps, as ``bench_vector.py``'s default workload) and, before the
timed part, writes ``/tmp/perf-PID.map`` (perf's format for JIT code: start, size, name per line) for every
function of the compiled step's module (``fused.batch_step`` and the callees numba linked into it, which are the
copies that run), with their addresses from numba's library. Then it runs ``perf record -p PID`` on itself for
``--seconds`` and prints ``perf report``'s share per symbol: our kernels, libm, numba's runtime (``NRT_*``),
malloc, Python. ``--keep DIR`` also writes ``perf.data``, the map and each function's code bytes (``*.bin``,
disassemble with ``objdump -D -b binary -mi386:x86-64 --adjust-vma=ADDRESS FILE``) into DIR, to find hot loops.

Needs ``perf`` (Linux) and a kernel that lets a user profile its own processes (``perf_event_paranoid`` <= 2). A
function's size is the gap to the next one (numba's libraries give no sizes), which can swallow padding. The names
come from numba's internals (``CodeLibrary``'s module and engine): a dev tool, not an API.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _function_addresses(dispatcher: object) -> list[tuple[int, str]]:
    """(address, name) of every function defined in the module of ``dispatcher``'s compiled overload, sorted."""
    overloads = dispatcher.overloads  # type: ignore[attr-defined]
    lib = next(iter(overloads.values())).library
    try:
        names = [f.name for f in lib._shared_module.functions if not f.is_declaration]  # loaded from the cache
    except AttributeError:
        names = []
    if not names:
        # compiled in this process
        names = re.findall(r'^define[^@]*@"?([^"(\s]+)', lib.get_llvm_str(), re.MULTILINE)
    engine = lib._codegen._engine
    out = []
    for name in set(names):
        addr = engine.get_function_address(name)
        if addr:
            out.append((addr, name))
    return sorted(out)


def _short(name: str) -> str:
    """A mangled numba name without its type suffix (``_ZN15swarm_relay_env5comms16_network_degreesB3v70...``
    -> ``swarm_relay_env.comms._network_degrees``)."""
    m = re.match(r"_ZN((?:\d+[A-Za-z_][A-Za-z0-9_]*)+)", name.removeprefix("cfunc.").removeprefix("_ZN7cpython"))
    if not m and name.startswith("_ZN7cpython"):
        m = re.match(r"((?:\d+[A-Za-z_][A-Za-z0-9_]*)+)", name[len("_ZN7cpython"):])
    if not m:
        return name
    parts, rest = [], m.group(1)
    while rest and rest[0].isdigit():
        k = re.match(r"\d+", rest).group(0)  # type: ignore[union-attr]
        ln = int(k)
        parts.append(rest[len(k):len(k) + ln])
        rest = rest[len(k) + ln:]
    prefix = "cpython wrapper of " if name.startswith("_ZN7cpython") else "cfunc wrapper of " if name.startswith(
        "cfunc.") else ""
    return prefix + ".".join(parts)


def _maps() -> list[tuple[int, int]]:
    spans = []
    with open("/proc/self/maps") as f:
        for line in f:
            lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
            spans.append((lo, hi))
    return spans


def write_perf_map(dispatcher: object, keep: Path | None) -> Path:
    """Write ``/tmp/perf-PID.map`` for ``dispatcher``'s module (and, with ``keep``, each function's code bytes)."""
    import ctypes

    funcs = _function_addresses(dispatcher)
    if not funcs:
        raise SystemExit("no compiled functions found to name (numba's internals changed?)")
    spans = _maps()
    path = Path(f"/tmp/perf-{os.getpid()}.map")
    lines = []
    for (addr, name), nxt in zip(funcs, [*funcs[1:], (funcs[-1][0] + 4096, "")]):
        hi = next((h for lo, h in spans if lo <= addr < h), addr + 1)
        size = max(1, min(nxt[0], hi) - addr)
        lines.append(f"{addr:x} {size:x} {_short(name)}\n")
        if keep is not None:
            safe = re.sub(r"[^A-Za-z0-9_.]", "_", _short(name))[-80:]
            (keep / f"{safe}_{addr:x}.bin").write_bytes(ctypes.string_at(addr, size))
    path.write_text("".join(lines))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--physics", default="kinematic", choices=["kinematic", "pymunk"])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--keep", type=Path, default=None, help="a directory for perf.data, the map and code bytes")
    args = ap.parse_args()
    if shutil.which("perf") is None:
        raise SystemExit("perf is not installed (Debian: apt install linux-perf)")

    from swarm_relay_env import fused, swarm_relay_v0

    b, n = args.batch, args.robots
    env = swarm_relay_v0.vector_env(num_envs=b, n_robots=n, physics=args.physics, terminate_on_connection=False,
                                    max_cycles=10_000_000)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1.0, 1.0, (50, b, n, 2)).astype(np.float32)
    k = 0
    for k in range(300):  # compile or load, and leave the start's crowd
        env.step_arrays(acts[(k // 100) % 50])
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
    perf_map = write_perf_map(fused.batch_step, args.keep)
    out_dir = args.keep if args.keep is not None else Path(tempfile.mkdtemp(prefix="profile_step_"))
    data = out_dir / "perf.data"
    rec = subprocess.Popen(["perf", "record", "-F", "2000", "-p", str(os.getpid()), "-o", str(data), "--",
                            "sleep", str(args.seconds)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    time.sleep(0.5)  # perf attaches
    t0, steps = time.process_time(), 0
    while rec.poll() is None:
        env.step_arrays(acts[(k // 100) % 50])
        k += 1
        steps += 1
    cpu = time.process_time() - t0
    err = rec.stderr.read().decode() if rec.stderr else ""
    if rec.returncode != 0 or not data.exists():
        raise SystemExit(f"perf record failed (status {rec.returncode}): {err.strip()}")
    rep = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--sort", "symbol", "--stdio"],
                         capture_output=True, text=True, check=False).stdout
    print(f"{args.physics}, B = {b}, N = {n}: {steps} steps in {cpu:.1f} s CPU while profiled, "
          f"{steps * b * n / cpu / 1e6:.2f} M robot-steps/s (perf's sampling slows it)")
    print("| share | symbol |\n|---|---|")
    shown = 0
    for line in rep.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+\[\.\]\s+(.*?)\s*$", line) or re.match(r"\s*([\d.]+)%\s+\[k\]\s+(.*?)\s*$",
                                                                             line)
        if m and shown < args.top:
            symbol = re.sub(r"(\s+-)+$", "", m.group(2))
            print(f"| {m.group(1)} % | {symbol} |")
            shown += 1
    if args.keep is None:
        shutil.rmtree(out_dir, ignore_errors=True)
        perf_map.unlink(missing_ok=True)
    else:
        shutil.copy(perf_map, args.keep / perf_map.name)
        print(f"kept: {args.keep}/perf.data, {perf_map.name}, the code bytes (*.bin)", file=sys.stderr)


if __name__ == "__main__":
    main()
