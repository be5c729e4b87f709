"""PyTorch peer for `cargo xtask bench nn`: the same networks, batches and steps.

One-shot: `python torch_mlp.py [THREADS ...]` prints one JSON object
{"torch": version, "cases": [{"name", "threads", "samples_per_s"}]} with the median of several
repeats of every case, for each thread count given (default 1 2).

Paired (what `cargo xtask bench nn --torch PYTHON` uses): `python torch_mlp.py --serve` prints
{"torch": version} and then, for each line `NAME THREADS` read from stdin, measures that one case
and prints one JSON line {"name", "threads", "samples_per_s"}; the networks and batches are built
once. The caller then times its own case right before or after, so both see the same state of
a noisy machine.
"""
import json
import statistics
import sys
import time

import torch

NETS = {"actor": [262, 512, 256, 128, 16], "critic": [488, 512, 256, 128, 1]}


def mlp(sizes):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ELU())
    return torch.nn.Sequential(*layers)


def median_rate(fn, samples, repeats):
    fn()  # warm-up
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        rates.append(samples / (time.perf_counter() - t))
    return statistics.median(rates)


class Case:
    """One case: `kind` is forward_b1024, train_b6144 or forward_b1."""

    def __init__(self, net, kind):
        sizes = NETS[net]
        self.kind = kind
        self.net = mlp(sizes)
        if kind == "forward_b1024":
            self.x = torch.randn(1024, sizes[0])
        elif kind == "train_b6144":
            self.init = {k: v.clone() for k, v in self.net.state_dict().items()}
            self.x = torch.randn(6144, sizes[0])
            self.g = torch.randn(6144, sizes[-1])
        elif kind == "forward_b1":
            self.x = torch.randn(1, sizes[0])
        else:
            raise ValueError(f"unknown case kind {kind!r}")

    def measure(self):
        if self.kind == "forward_b1024":
            with torch.no_grad():
                return median_rate(lambda: self.net(self.x), 1024, 15)
        if self.kind == "train_b6144":
            # every measurement starts from the same weights and a fresh Adam (steps on
            # drifted weights run into other arithmetic: saturated ELUs, subnormal gradients)
            self.net.load_state_dict(self.init)
            opt = torch.optim.Adam(self.net.parameters(), lr=1e-3)

            def step():
                opt.zero_grad(set_to_none=False)
                (self.net(self.x) * self.g).sum().backward()
                opt.step()
            return median_rate(step, 6144, 9)

        def hundred():
            for _ in range(100):
                self.net(self.x)
        with torch.no_grad():
            return median_rate(hundred, 100, 15)


def parse(name):
    net, _, kind = name.partition("_")
    if net not in NETS:
        raise ValueError(f"unknown network in case {name!r}")
    return net, kind


def serve():
    print(json.dumps({"torch": torch.__version__}), flush=True)
    cases = {}
    for line in sys.stdin:
        if not line.strip():
            continue
        name, threads = line.split()
        threads = int(threads)
        torch.set_num_threads(threads)
        key = (name, threads)
        if key not in cases:
            cases[key] = Case(*parse(name))
        rate = cases[key].measure()
        print(json.dumps({"name": name, "threads": threads, "samples_per_s": rate}), flush=True)


def main():
    if sys.argv[1:] == ["--serve"]:
        serve()
        return
    threads = [int(a) for a in sys.argv[1:]] or [1, 2]
    cases = []
    for n in threads:
        torch.set_num_threads(n)
        kinds = ["forward_b1024", "train_b6144"] + (["forward_b1"] if n == 1 else [])
        for kind in kinds:
            for net in NETS:
                r = Case(net, kind).measure()
                cases.append({"name": f"{net}_{kind}", "threads": n, "samples_per_s": r})
    print(json.dumps({"torch": torch.__version__, "cases": cases}))


if __name__ == "__main__":
    main()
