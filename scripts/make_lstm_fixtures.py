#!/usr/bin/python3
"""Writes the PyTorch reference fixtures of the LSTM engine's tests.

Each case holds random weights of a PyTorch module (nn.LSTM with one layer,
then nn.Linear and a softmax over the classes) as a wentwrong ModelBundle in
protobuf's JSON mapping, an input sequence, and what PyTorch computes for it:
the LSTM's hidden states and the class probabilities of every step. Each
case also records a few training steps from those weights on per-step
labels: the mean cross-entropy before each step, and the parameters after
torch.nn.utils.clip_grad_norm_ and torch.optim.Adam. The tests check that
the engine and its trainer compute the same
(tests/engine/identify/lstm/lstm_torch_test.cc).

Rerun (needs Debian's python3-torch: apt-get install python3-torch), from the
repository root:

    /usr/bin/python3 scripts/make_lstm_fixtures.py \
        tests/engine/identify/lstm/fixtures/torch_reference.json

The output is deterministic for the seeds below.
"""

import json
import sys

import numpy
import torch


def f32(v):
    """A float32 value as the shortest decimal that reads back as it."""
    return float(str(numpy.float32(v)))


# (name, input size, hidden size, classes, steps, weight scale, seed). The
# scale widens PyTorch's default initialisation so that gates saturate and
# the nonlinearities are exercised; sizes cover the engine's vector tiles and
# their scalar tails.
CASES = [
    ("tiny", 3, 4, 3, 7, 1.0, 11),
    ("tiles", 12, 20, 4, 12, 2.0, 12),
]
# The training steps: Adam's learning rate, the clipping norm (small enough
# to clip) and the number of updates.
TRAIN_LR = 0.05
TRAIN_CLIP = 0.2
TRAIN_UPDATES = 3


def tensor_json(t):
    t = t.detach().to(torch.float32).contiguous()
    return {"shape": list(t.shape), "values": [f32(v) for v in t.flatten()]}


def make_case(name, inputs, hidden, classes, steps, scale, seed):
    torch.manual_seed(seed)
    lstm = torch.nn.LSTM(inputs, hidden, num_layers=1, batch_first=True)
    linear = torch.nn.Linear(hidden, classes)
    with torch.no_grad():
        for p in list(lstm.parameters()) + list(linear.parameters()):
            p.mul_(scale)
    x = torch.randn(1, steps, inputs) * 1.5
    with torch.no_grad():
        out, _ = lstm(x)
        probs = torch.softmax(linear(out), dim=-1)
    params = params_json(lstm, linear)
    bundle = {
        "format": "wentwrong.model.v1",
        "engine": "lstm",
        "classes": ["safe"] + ["class%d" % k for k in range(1, classes)],
        "parameters": params,
        "hyperparameters": {"input": inputs, "hidden": hidden,
                            "classes": classes},
    }
    rows = lambda m: [[f32(v) for v in row] for row in m]
    labels = torch.randint(0, classes, (steps,))
    losses = train(lstm, linear, x, labels)
    return {
        "name": name,
        "bundle": bundle,
        "x": rows(x[0]),
        "hidden_states": rows(out[0]),
        "probs": rows(probs[0]),
        "labels": [int(v) for v in labels],
        "train": {"lr": TRAIN_LR, "clip": TRAIN_CLIP,
                  "updates": TRAIN_UPDATES, "losses": losses,
                  "parameters": params_json(lstm, linear)},
    }


def params_json(lstm, linear):
    return {
        "lstm.weight_ih_l0": tensor_json(lstm.weight_ih_l0),
        "lstm.weight_hh_l0": tensor_json(lstm.weight_hh_l0),
        "lstm.bias_ih_l0": tensor_json(lstm.bias_ih_l0),
        "lstm.bias_hh_l0": tensor_json(lstm.bias_hh_l0),
        "linear.weight": tensor_json(linear.weight),
        "linear.bias": tensor_json(linear.bias),
    }


def train(lstm, linear, x, labels):
    """TRAIN_UPDATES Adam steps on the mean cross-entropy of every step."""
    params = list(lstm.parameters()) + list(linear.parameters())
    optimiser = torch.optim.Adam(params, lr=TRAIN_LR)
    losses = []
    for _ in range(TRAIN_UPDATES):
        optimiser.zero_grad()
        out, _ = lstm(x)
        loss = torch.nn.functional.cross_entropy(linear(out[0]), labels)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, TRAIN_CLIP)
        optimiser.step()
        losses.append(float(loss))
    return losses


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: make_lstm_fixtures.py OUT.json")
    cases = [make_case(*c) for c in CASES]
    doc = {"generator": "scripts/make_lstm_fixtures.py",
           "torch": torch.__version__, "cases": cases}
    with open(sys.argv[1], "w") as f:
        json.dump(doc, f, separators=(",", ":"))
        f.write("\n")


if __name__ == "__main__":
    main()
