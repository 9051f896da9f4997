#!/usr/bin/env python3
"""Time in PyTorch on CPU what `cargo bench -p eftb-baselines --bench rnn` times in Rust.

A 64-unit GRU (and LSTM) fed 64 inputs, over a 25-step x 32-episode batch (time-major), one
thread by default (torch.set_num_threads(1)):

* `forward`: nn.GRU over the whole sequence, no autograd (Rust `gru64_forward_T25_B32`);
* `forward_backward`: nn.GRU over the whole sequence, then out.backward(d_out): gradients of
  the weights and of the inputs (Rust `gru64_forward_backward_T25_B32`);
* `forward_backward_starts_bptt10`: as the references run sequences with episode starts, one
  step at a time: the state zeroed where a row starts an episode and detached every 10 steps,
  nn.GRUCell (nn.LSTMCell) per step (Rust `gru64_forward_backward_T25_B32_starts_bptt10`, the
  same starts);
* `step_batch32`, `step_batch1`: one nn.GRUCell step without autograd (acting).

    python3 scripts/bench_rnn_torch.py [--threads 1] [--iters 300] [--repeats 5]

Each figure is the median over `--repeats` timed blocks of `--iters` calls, after a warm-up,
in microseconds per call: the process's CPU time (what the Rust bench reports, so that other
jobs on a shared machine do not count) and wall time.
"""
import argparse
import statistics
import time

import torch
import torch.nn as nn

T, B, I, H = 25, 32, 64, 64


def timed(fn, iters, repeats):
    """Median microseconds per call over `repeats` blocks: (process CPU time, wall time)."""
    for _ in range(max(iters // 5, 10)):
        fn()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(iters):
            fn()
        cpu.append((time.process_time() - c0) / iters * 1e6)
        wall.append((time.perf_counter() - w0) / iters * 1e6)
    return statistics.median(cpu), statistics.median(wall)


def bench(name, lstm, iters, repeats):
    torch.manual_seed(0)
    seq = (nn.LSTM if lstm else nn.GRU)(I, H)
    cell = (nn.LSTMCell if lstm else nn.GRUCell)(I, H)
    x = (torch.rand(T, B, I) * 2 - 1).requires_grad_()
    d_out = torch.rand(T, B, H) * 2 - 1
    h0 = torch.zeros(1, B, H)
    state0 = (h0, torch.zeros(1, B, H)) if lstm else h0
    # The Rust bench's starts: row b starts an episode at step t when (t + b) % 10 == 0.
    starts = torch.tensor([[(t + b) % 10 == 0 for b in range(B)] for t in range(T)])
    keep = (~starts).float().unsqueeze(2)

    def forward():
        with torch.no_grad():
            seq(x, state0)

    def forward_backward():
        seq.zero_grad(set_to_none=True)
        x.grad = None
        out, _ = seq(x, state0)
        out.backward(d_out)

    def forward_backward_starts_bptt10():
        cell.zero_grad(set_to_none=True)
        x.grad = None
        h = torch.zeros(B, H)
        c = torch.zeros(B, H)
        outs = []
        for t in range(T):
            if t > 0 and t % 10 == 0:
                h, c = h.detach(), c.detach()
            h = h * keep[t]
            if lstm:
                h, c = cell(x[t], (h, c * keep[t]))
            else:
                h = cell(x[t], h)
            outs.append(h)
        torch.stack(outs).backward(d_out)

    def step(rows):
        xs = x[0, :rows].detach()
        hs = torch.zeros(rows, H)
        st = (hs, torch.zeros(rows, H)) if lstm else hs

        def run():
            with torch.no_grad():
                cell(xs, st)

        return run

    for label, fn in [
        ("forward", forward),
        ("forward_backward", forward_backward),
        ("forward_backward_starts_bptt10", forward_backward_starts_bptt10),
        ("step_batch32", step(32)),
        ("step_batch1", step(1)),
    ]:
        cpu, wall = timed(fn, iters, repeats)
        print(f"{name}_{label}: {cpu:.1f} us CPU ({wall:.1f} us wall)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--iters", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, T {T} B {B} I {I} H {H}")
    bench("gru64", False, args.iters, args.repeats)
    bench("lstm64", True, args.iters, args.repeats)


if __name__ == "__main__":
    main()
