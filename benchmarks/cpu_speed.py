"""How fast this CPU is right now: 40 forward + backward passes of one 3 × 3 convolution (16 × 32 × 64²,
32 channels) on 2 threads. A shared or throttled machine's speed drifts (session 17: the same training
658 s, 796 s, 916 s within 70 minutes); run this beside a timing to say which speed it had. A
spot check, not a prediction: session 18's two fresh-clone demos started at 1.70 s and 1.13 s, and the
second trained slower (21.5 against 26.2 CPU minutes for the same steps).

    .venv/bin/python benchmarks/cpu_speed.py        # prints seconds (session 17's machine: 1.2–1.9 s)
"""
import time

import torch


def main() -> None:
    torch.set_num_threads(2)
    torch.manual_seed(0)
    x = torch.randn(16, 32, 64, 64)
    conv = torch.nn.Conv2d(32, 32, 3, padding=1)
    for _ in range(3):
        conv(x)
    t0 = time.perf_counter()
    for _ in range(40):
        conv(x).sum().backward()
    print(f"{time.perf_counter() - t0:.2f} s  ({time.strftime('%Y-%m-%d %H:%M:%S')})")


if __name__ == "__main__":
    main()
