"""What syncing each checkpoint to the disk costs: a long streamed run with ``fsync`` (the default)
against the same run without, in the same process, alternated so that both see the same machine.

The run is the explore recipe's recording of the paper's circuit (16 systems, half learning,
fused stepping, a sample every 100 steps) streamed to a folder on the disk the runs use. A
checkpoint is saved every ``--checkpoint-seconds`` of wall time (default 1 s: sixty times as often
as a recipe's 60 s, so the figure bounds the cost from above). Printed: each mode's best wall time
over ``--repeats`` runs, their ratio (fsync / no fsync), the checkpoints made, the mean time one
takes in each mode, and from their difference the sync's share of a run that saves a checkpoint
every 60 s (the default; the walls' ratio is within a busy machine's noise, the checkpoints' own
time is not).

    python -m benchmarks.bench_fsync                        # 2e4 simulated s, about a minute
    python -m benchmarks.bench_fsync --seconds 1e5 --checkpoint-seconds 60
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import torch

from benchmarks.results import save_results
from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.recording import Recorder

#: the explore recipe's recorded keys
RECORD = ["controller.mu", "controller.E_d", "performance.E", "phase.phi", "plasticity.w"]


def timed_run(sim: Simulator, state, seconds: float, folder: Path, fsync: bool) -> tuple[float, list[float]]:
    """The wall time of one streamed run and the time each of its checkpoints took."""
    flushes: list[float] = []
    flush = Recorder.flush

    def timed(self, *args, **kwargs):
        start = time.perf_counter()
        flush(self, *args, **kwargs)
        flushes.append(time.perf_counter() - start)

    Recorder.flush = timed
    try:
        start = time.perf_counter()
        sim.run(state, seconds, out_dir=folder, fsync=fsync)
        return time.perf_counter() - start, flushes
    finally:
        Recorder.flush = flush


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=2e4, help="simulated seconds of each run (default 2e4)")
    p.add_argument("--batch", type=int, default=16, help="systems (half basic, half learning)")
    p.add_argument("--checkpoint-seconds", type=float, default=1.0, help="wall seconds between checkpoints")
    p.add_argument("--repeats", type=int, default=2, help="runs of each mode, alternated (the best is kept)")
    p.add_argument("--dir", type=Path, default=Path("runs"), help="where the run folders go (removed after)")
    p.add_argument("--json", type=Path, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    learning = torch.tensor([float(b >= args.batch // 2) for b in range(args.batch)], dtype=torch.float64)
    circuit = massspring_circuit(PaperConfig(learning=learning))
    sim = Simulator(
        circuit,
        0.01,
        record=RECORD,
        every=100,
        chunk=5000,
        stepping="fused",
        checkpoint_seconds=args.checkpoint_seconds,
        progress=False,
    )
    args.dir.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix="bench-fsync-", dir=args.dir))
    try:
        state = sim.run(circuit.initial_state(args.batch), 10.0).state  # compiles
        found: dict[bool, list[tuple[float, list[float]]]] = {False: [], True: []}
        for r in range(args.repeats):
            for fsync in (False, True):
                found[fsync].append(timed_run(sim, state, args.seconds, scratch / f"{fsync}-{r}", fsync))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    best = {fsync: min(runs, key=lambda x: x[0]) for fsync, runs in found.items()}
    results = {
        "seconds": args.seconds,
        "batch": args.batch,
        "checkpoint_seconds": args.checkpoint_seconds,
        "wall_s": {"fsync": best[True][0], "no_fsync": best[False][0]},
        "ratio": best[True][0] / best[False][0],
        "checkpoints": {"fsync": len(best[True][1]), "no_fsync": len(best[False][1])},
        "ms_per_checkpoint": {
            k: 1e3 * sum(best[v][1]) / len(best[v][1]) for k, v in (("fsync", True), ("no_fsync", False))
        },
    }
    # the walls' ratio is within the machine's noise on a busy machine; the checkpoints' own time
    # is not, and the sync's share of a recipe's minute between checkpoints follows from it
    extra_ms = results["ms_per_checkpoint"]["fsync"] - results["ms_per_checkpoint"]["no_fsync"]
    results["sync_ms_per_checkpoint"] = extra_ms
    results["share_at_60_s"] = extra_ms / 60e3
    print(
        f"fsync: {args.seconds:.3g} simulated s x {args.batch} systems,"
        f" a checkpoint every {args.checkpoint_seconds:g} s:"
        f" {results['wall_s']['fsync']:.2f} s with fsync, {results['wall_s']['no_fsync']:.2f} s without,"
        f" ratio {results['ratio']:.3f}; {results['checkpoints']['fsync']} checkpoints,"
        f" {results['ms_per_checkpoint']['fsync']:.1f} ms each with fsync,"
        f" {results['ms_per_checkpoint']['no_fsync']:.1f} ms without: the sync costs {extra_ms:.1f} ms a checkpoint,"
        f" {100 * results['share_at_60_s']:.3f}% of a run checkpointed every 60 s (the default)"
    )
    return save_results(results, args.json)


if __name__ == "__main__":
    main()
