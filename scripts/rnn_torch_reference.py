#!/usr/bin/env python3
"""Check the Rust GRU and LSTM (baselines/src/rnn) against torch.nn.GRU / torch.nn.LSTM.

Run by hand (PyTorch is not a dependency of the repository, and CI does not run this):

    cargo run --release -p eftb-baselines --example rnn_reference -- /tmp/rnn_reference.json
    python3 scripts/rnn_torch_reference.py /tmp/rnn_reference.json [--tol 1e-5]

For each case the Rust side wrote (the weights under PyTorch's names, inputs, initial state,
episode starts, truncation length, the loss L = sum(out * d_out) + sum(last * d_last), and its
own outputs, final state and gradients), this script loads the weights into a one-layer
nn.GRU / nn.LSTM, runs it one step at a time (zeroing a row's state where it starts an episode,
detaching the state every `bptt` steps), backpropagates L with autograd, and compares every
value: the outputs, the final state, the gradients of weight_ih_l0, weight_hh_l0, bias_ih_l0,
bias_hh_l0, of the inputs and of the initial state. An error is |rust - torch| / max(1, |torch|);
every one must be within --tol (1e-5). It does so twice: with PyTorch in float64 (the
equations' exact values, against which the Rust f32 figures are judged) and in float32 (what
PyTorch itself computes). A case without starts or truncation is also run through nn.GRU /
nn.LSTM over the whole sequence in one call, to check the step-by-step loop against it.

Exit status 0 when every comparison is within the tolerance, 1 otherwise.
"""
import argparse
import json
import sys

import torch


def tensor(values, shape, dtype):
    # The Rust values are f32: read them as f32, then widen, so float64 sees the same numbers.
    return torch.tensor(values, dtype=torch.float32).view(*shape).to(dtype)


def build(case, dtype):
    i_n, h, lstm = case["input"], case["hidden"], case["cell"] == "lstm"
    g = 4 if lstm else 3
    mod = (torch.nn.LSTM if lstm else torch.nn.GRU)(i_n, h, num_layers=1)
    mod = mod.to(dtype)
    with torch.no_grad():
        mod.weight_ih_l0.copy_(tensor(case["weight_ih"], (g * h, i_n), dtype))
        mod.weight_hh_l0.copy_(tensor(case["weight_hh"], (g * h, h), dtype))
        mod.bias_ih_l0.copy_(tensor(case["bias_ih"], (g * h,), dtype))
        mod.bias_hh_l0.copy_(tensor(case["bias_hh"], (g * h,), dtype))
    return mod


def run(case, dtype):
    """PyTorch's outputs, final state and gradients for one case."""
    t_n, b_n, i_n, h = case["steps"], case["batch"], case["input"], case["hidden"]
    lstm = case["cell"] == "lstm"
    s = 2 * h if lstm else h
    mod = build(case, dtype)
    x = tensor(case["x"], (t_n, b_n, i_n), dtype).requires_grad_()
    s0 = tensor(case["state0"], (b_n, s), dtype).requires_grad_()
    starts = torch.tensor(case["starts"], dtype=torch.bool).view(t_n, b_n)
    bptt = case["bptt"]
    hs, cs = s0[:, :h], (s0[:, h:] if lstm else None)
    outs = []
    for t in range(t_n):
        if bptt is not None and t > 0 and t % bptt == 0:
            hs = hs.detach()
            cs = cs.detach() if lstm else None
        keep = (~starts[t]).to(dtype).unsqueeze(1)
        hs = hs * keep
        if lstm:
            cs = cs * keep
            o, (hn, cn) = mod(x[t : t + 1], (hs.unsqueeze(0).contiguous(), cs.unsqueeze(0).contiguous()))
            hs, cs = hn[0], cn[0]
        else:
            o, hn = mod(x[t : t + 1], hs.unsqueeze(0).contiguous())
            hs = hn[0]
        outs.append(o[0])
    out = torch.stack(outs)
    last = torch.cat([hs, cs], 1) if lstm else hs
    d_out = tensor(case["d_out"], (t_n, b_n, h), dtype)
    d_last = tensor(case["d_last"], (b_n, s), dtype)
    loss = (out * d_out).sum() + (last * d_last).sum()
    loss.backward()
    got = {
        "out": out.detach(),
        "last": last.detach(),
        "d_weight_ih": mod.weight_ih_l0.grad,
        "d_weight_hh": mod.weight_hh_l0.grad,
        "d_bias_ih": mod.bias_ih_l0.grad,
        "d_bias_hh": mod.bias_hh_l0.grad,
        "d_x": x.grad,
        "d_state0": s0.grad,
    }
    if bptt is None and not any(case["starts"]):
        # The loop against the module's own whole-sequence call.
        with torch.no_grad():
            h0 = s0[:, :h].unsqueeze(0).contiguous()
            whole = mod(x, (h0, s0[:, h:].unsqueeze(0).contiguous()) if lstm else h0)[0]
        got["out (whole-sequence call)"] = whole
    return {k: v.detach().flatten().to(torch.float64) for k, v in got.items()}


def compare(case, dtype, tol):
    ref = run(case, dtype)
    rust = case["rust"]
    worst, ok = 0.0, True
    for name, want in ref.items():
        key = "out" if name.startswith("out (") else name
        have = torch.tensor(rust[key], dtype=torch.float32).to(torch.float64)
        if have.shape != want.shape:
            print(f"    {name}: shape {tuple(have.shape)} vs torch {tuple(want.shape)}")
            ok = False
            continue
        err = ((have - want).abs() / want.abs().clamp(min=1.0)).max().item() if want.numel() else 0.0
        worst = max(worst, err)
        if not err <= tol:
            print(f"    {name}: error {err:.3g} above {tol:g}")
            ok = False
    return ok, worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("path", help="the JSON written by `--example rnn_reference`")
    ap.add_argument("--tol", type=float, default=1e-5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    with open(args.path) as f:
        cases = json.load(f)["cases"]
    failed = 0
    print(f"torch {torch.__version__}, {len(cases)} cases, tolerance {args.tol:g}")
    for n, case in enumerate(cases):
        label = (
            f"{case['cell']} {case['input']}->{case['hidden']} T {case['steps']} B {case['batch']} "
            f"starts {int(any(case['starts']))} bptt {case['bptt']}"
        )
        for dtype in (torch.float64, torch.float32):
            ok, worst = compare(case, dtype, args.tol)
            print(f"case {n}: {label}, torch {str(dtype)[6:]}: worst error {worst:.3g} {'ok' if ok else 'FAIL'}")
            failed += not ok
    print("all within tolerance" if failed == 0 else f"{failed} comparisons FAILED")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
