"""Monte-Carlo seed derivation: a chunk costs O(chunk), wherever it sits in the campaign.

``python benchmarks/bench_seeds.py [--n 1000000] [--chunk 500] [--out benchmarks/seeds.json]``

Environment i's seed sequence is ``SeedSequence(seed, spawn_key=(i,))``, the
i-th child ``SeedSequence(seed).spawn(n)`` would give (checked here on a sample),
built directly. Printed: the time to derive the seeds of the first and the last
chunk of an n-plant campaign, the time for all n, and what re-spawning every
seed in every chunk (the old way) would cost over the whole campaign.
"""

from __future__ import annotations

import time

import numpy as np
from _report import write_result  # benchmarks/: the script's own folder

from heli_mj.apps.montecarlo import env_seeds
from heli_mj.cli.parser import Parser


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    from heli_mj.argtypes import positive_int

    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=positive_int, default=1_000_000)
    ap.add_argument("--chunk", type=positive_int, default=500)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    n, chunk = a.n, a.chunk
    sample = np.random.SeedSequence(0).spawn(2 * chunk)
    same = all(
        np.array_equal(x.generate_state(8), y.generate_state(8)) for x, y in zip(sample, env_seeds(0, 2 * chunk))
    )
    first = _best(lambda: env_seeds(0, chunk, 0))
    last = _best(lambda: env_seeds(0, chunk, n - chunk))
    t0 = time.perf_counter()
    env_seeds(0, n)
    whole = time.perf_counter() - t0
    old_per_chunk = whole  # spawning all n seeds, as each chunk used to
    res = {
        "n": n,
        "chunk": chunk,
        "identical_to_spawn": same,
        "first_chunk_s": first,
        "last_chunk_s": last,
        "all_seeds_s": whole,
        "old_whole_campaign_s": old_per_chunk * (n // chunk),
    }
    print(f"seeds identical to SeedSequence(0).spawn: {same}")
    print(f"chunk of {chunk}: first {first * 1e3:.2f} ms, last (start {n - chunk}) {last * 1e3:.2f} ms")
    print(f"all {n} seeds: {whole:.2f} s; re-spawning all of them in each of {n // chunk} chunks: "
          f"{res['old_whole_campaign_s'] / 3600:.1f} h")  # fmt: skip
    if a.out:
        write_result(a.out, res)


if __name__ == "__main__":
    main()
