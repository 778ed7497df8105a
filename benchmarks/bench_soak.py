"""Soak: a long run of the paper's circuit streamed to disk, with the process's memory sampled.

The figure is 1e6 simulated seconds (1e8 RK4 steps at dt = 0.01) of the explore recipe's
recording (every 100 steps); ``--seconds`` sets the length, so a shorter soak can be run on a
busy machine. The run uses the fused step (``stepping="fused"``, the recipes' default;
``--eager`` for the eager path, about 5 ms a step) and saves a checkpoint every
``--checkpoint-seconds`` of wall time, as a long recipe run does.

Printed: the resident memory at the start of the soak (after a short warm-up run that compiles)
and its peak during the soak, as a ratio (goal: within 10%), split into anonymous memory (the
heap: tensors, Python objects) and file-backed pages (the memory-mapped records, which the
recorder maps anew at each checkpoint so the pages already written leave the process); and the
bytes the run folder holds per simulated second. Linux only (it reads ``/proc/self/status``).

    python -m benchmarks.bench_soak                      # 1e6 s (long: about 1e8 steps)
    python -m benchmarks.bench_soak --seconds 1e4        # a short soak
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import threading
import time
from pathlib import Path

import torch

from benchmarks.results import save_results
from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit

#: the explore recipe's recorded keys
RECORD = ["controller.mu", "controller.E_d", "performance.E", "phase.phi", "plasticity.w"]
#: /proc/self/status fields sampled (kB)
FIELDS = ("VmRSS", "RssAnon", "RssFile", "RssShmem")


def memory_kb() -> dict[str, int]:
    """The process's resident memory by kind, in kB."""
    found = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        name, _, value = line.partition(":")
        if name in FIELDS:
            found[name] = int(value.split()[0])
    return found


class Sampler(threading.Thread):
    """Samples :func:`memory_kb` every ``interval`` seconds and keeps the peak of each field."""

    def __init__(self, interval: float) -> None:
        super().__init__(daemon=True)
        self.interval = interval
        self.peak = memory_kb()
        self.samples = 0
        self._done = threading.Event()

    def run(self) -> None:
        while not self._done.wait(self.interval):
            now = memory_kb()
            self.peak = {k: max(v, now[k]) for k, v in self.peak.items()}
            self.samples += 1

    def stop(self) -> dict[str, int]:
        self._done.set()
        self.join()
        return self.peak


def folder_bytes(folder: Path) -> tuple[int, int]:
    """The apparent size of the files under ``folder`` and the bytes they occupy on disk."""
    files = [p.stat() for p in folder.rglob("*") if p.is_file()]
    return sum(s.st_size for s in files), sum(s.st_blocks * 512 for s in files)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=1e6, help="simulated seconds (default 1e6)")
    p.add_argument("--batch", type=int, default=1, help="systems (half basic, half learning when > 1)")
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--every", type=int, default=100, help="record every this many steps")
    p.add_argument("--checkpoint-seconds", type=float, default=60.0, help="wall seconds between checkpoints")
    p.add_argument("--eager", action="store_true", help="eager stepping (no compile)")
    p.add_argument("--interval", type=float, default=0.25, help="wall seconds between memory samples")
    p.add_argument("--out", type=Path, help="keep the run folder here (default: a temporary one, removed)")
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    learning = torch.tensor([float(b >= args.batch // 2) for b in range(args.batch)], dtype=torch.float64)
    circuit = massspring_circuit(PaperConfig(dt=args.dt, learning=learning if args.batch > 1 else 1.0))
    sim = Simulator(
        circuit,
        args.dt,
        record=RECORD,
        every=args.every,
        chunk=args.every,
        stepping="loop" if args.eager else "fused",
        checkpoint_seconds=args.checkpoint_seconds,
        progress=False,
    )
    scratch = Path(tempfile.mkdtemp(prefix="soak-"))
    folder = args.out or scratch / "run"
    try:
        start = time.perf_counter()
        state = sim.run(circuit.initial_state(args.batch), 10 * args.every * args.dt, out_dir=scratch / "warm").state
        warm_s = time.perf_counter() - start
        initial = memory_kb()
        sampler = Sampler(args.interval)
        sampler.start()
        start = time.perf_counter()
        run = sim.run(state, args.seconds, out_dir=folder)
        wall = time.perf_counter() - start
        peak = sampler.stop()
        apparent, on_disk = folder_bytes(folder)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    steps = run.steps * args.batch
    results = {
        "seconds": args.seconds,
        "batch": args.batch,
        "steps": run.steps,
        "mode": "eager" if args.eager else "fused",
        "warm_up_s": warm_s,
        "wall_s": wall,
        "us_per_system_step": 1e6 * wall / steps,
        "initial_kb": initial,
        "peak_kb": peak,
        "memory_samples": sampler.samples,
        "peak_over_initial": peak["VmRSS"] / initial["VmRSS"],
        "anon_peak_over_initial": peak["RssAnon"] / initial["RssAnon"],
        "folder_bytes": apparent,
        "folder_bytes_on_disk": on_disk,
        "bytes_per_simulated_second": apparent / args.seconds,
    }
    print(
        f"soak: {args.seconds:.3g} simulated s x {args.batch} system(s), {run.steps:.3g} steps ({results['mode']}),"
        f" {wall:.0f} s wall ({results['us_per_system_step']:.2f} us per system step; warm-up {warm_s:.0f} s)"
    )
    for name in FIELDS:
        print(f"  {name:8s} initial {initial[name] / 1024:8.1f} MiB  peak {peak[name] / 1024:8.1f} MiB")
    print(
        f"peak / initial resident memory: {results['peak_over_initial']:.3f} (anonymous:"
        f" {results['anon_peak_over_initial']:.3f}; goal <= 1.10; {sampler.samples} samples)"
    )
    print(
        f"run folder: {apparent / 1e6:.1f} MB ({on_disk / 1e6:.1f} MB on disk) ="
        f" {results['bytes_per_simulated_second']:.1f} bytes per simulated second"
    )
    return save_results(results, args.json)


if __name__ == "__main__":
    main()
