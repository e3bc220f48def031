"""Torch threads on a shared CPU: the package's default vs threads=1 vs threads=2, quiet and with one
competing CPU-bound process, all in one run.

    python -m benchmarks.bench_threads [--quick]

Each configuration is its own worker process (OpenMP's wait policy is fixed when torch loads), kept alive
for the whole run and timed in turn, round-robin, on the same BC train step (fp32, batch 256, the IMPALA
ResNet): `default` = what `gendgrl.train` does now (threads from the CPU affinity / cgroup quota, OpenMP
PASSIVE wait policy set by `import gendgrl`); `threads=1` and `threads=2` with the libgomp default wait
policy (torch's behaviour before); `threads=2 passive`. A round times every configuration quiet, then every
configuration while a busy-loop process competes for a core. Ratios are per round (same conditions) over
threads=1, then the median over rounds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

CONFIGS = {
    # name: (threads or None = resolved from the hardware, import gendgrl before torch (PASSIVE default))
    "default": (None, True),
    "threads=1": (1, False),
    "threads=2": (2, False),
    "threads=2 passive": (2, True),
}
_BUSY = "while True: pass"


def _worker(threads: int | None, gendgrl_first: bool) -> None:
    """Reads 'seconds' lines on stdin; answers each with one JSON line of samples/s over that long."""
    if gendgrl_first:
        import gendgrl  # noqa: F401  (sets OMP_WAIT_POLICY=PASSIVE before torch loads OpenMP)
    import torch

    from gendgrl import hardware
    from gendgrl.algos.bc import BC

    choice = hardware.resolve_threads(threads)
    hardware.apply_threads(choice)
    torch.manual_seed(0)
    module = BC()
    opt = torch.optim.Adam(module.parameters(), lr=5e-4)
    batch = {
        "observations": torch.randint(0, 256, (256, 64, 64, 3), dtype=torch.uint8),
        "actions": torch.randint(0, 15, (256,)),
    }

    def step() -> None:
        loss = module.compute_loss(batch)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()  # warm-up
    print(
        json.dumps({"threads": torch.get_num_threads(), "wait_policy": hardware.omp_wait_policy()}),
        flush=True,
    )
    for line in sys.stdin:
        seconds, steps, start = float(line), 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            step()
            steps += 1
        print(json.dumps({"samples_per_s": steps * 256 / (time.perf_counter() - start)}), flush=True)


def _start_worker(name: str) -> tuple[subprocess.Popen, dict]:
    threads, gendgrl_first = CONFIGS[name]
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}  # gendgrl's or libgomp's default
    args = [
        sys.executable,
        "-m",
        "benchmarks.bench_threads",
        "--worker",
        str(threads or 0),
        str(int(gendgrl_first)),
    ]
    proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    return proc, json.loads(proc.stdout.readline())


def _time(proc: subprocess.Popen, seconds: float) -> float:
    proc.stdin.write(f"{seconds}\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())["samples_per_s"]


def main(quick: bool = False) -> dict:
    from gendgrl import hardware

    rounds, seconds = (1, 3.0) if quick else (6, 6.0)
    workers = {name: _start_worker(name) for name in CONFIGS}
    print({name: info for name, (_, info) in workers.items()})
    rates: dict[str, dict[str, list[float]]] = {c: {n: [] for n in CONFIGS} for c in ("quiet", "contended")}
    load = {"quiet": [], "contended": []}
    try:
        for r in range(rounds):
            for condition in ("quiet", "contended"):
                busy = subprocess.Popen([sys.executable, "-c", _BUSY]) if condition == "contended" else None
                try:
                    load[condition].append(os.getloadavg()[0])  # how busy the shared machine was
                    for name, (proc, _) in workers.items():
                        rates[condition][name].append(_time(proc, seconds))
                finally:
                    if busy is not None:
                        busy.kill()
                        busy.wait()
                line = "  ".join(f"{n} {rates[condition][n][-1]:6.1f}" for n in CONFIGS)
                print(f"  round {r} {condition:9s}: {line} samples/s", flush=True)
    finally:
        for proc, _ in workers.values():
            proc.stdin.close()
            proc.wait()
    result: dict = {
        "machine": hardware.machine_description(precision="32-true"),
        "workload": "BC train step, IMPALA ResNet, fp32, batch 256",
        "rounds": rounds,
        "seconds_per_measurement": seconds,
        "workers": {name: info for name, (_, info) in workers.items()},
        "note": "the machine is shared with other users' jobs; load_average records how busy it was",
    }
    for condition, by_name in rates.items():
        base = np.array(by_name["threads=1"])
        result[condition] = {
            "load_average_1min": load[condition],
            "samples_per_s_median": {n: float(np.median(v)) for n, v in by_name.items()},
            "over_threads_1": {n: float(np.median(np.array(v) / base)) for n, v in by_name.items()},
        }
    for condition in ("quiet", "contended"):
        ratios = result[condition]["over_threads_1"]
        print(f"{condition}: " + ", ".join(f"{n} {x:.2f}x" for n, x in ratios.items()) + " of threads=1")
    return result


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        _worker(int(sys.argv[2]) or None, sys.argv[3] == "1")
    else:
        main(quick="--quick" in sys.argv)
