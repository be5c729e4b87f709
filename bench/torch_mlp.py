"""PyTorch peer for `cargo xtask bench nn`: the same networks, batches and steps.

Prints one JSON object {"cases": [{"name", "threads", "samples_per_s"}]} with the median of
several repeats, for each thread count given in argv (default 1 2).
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


def main():
    threads = [int(a) for a in sys.argv[1:]] or [1, 2]
    cases = []
    for n in threads:
        torch.set_num_threads(n)
        for name, sizes in NETS.items():
            net = mlp(sizes)
            x = torch.randn(1024, sizes[0])
            with torch.no_grad():
                r = median_rate(lambda: net(x), 1024, 15)
            cases.append({"name": f"{name}_forward_b1024", "threads": n, "samples_per_s": r})
            opt = torch.optim.Adam(net.parameters(), lr=1e-3)
            xb = torch.randn(6144, sizes[0])
            g = torch.randn(6144, sizes[-1])

            def train_step():
                opt.zero_grad(set_to_none=False)
                (net(xb) * g).sum().backward()
                opt.step()

            r = median_rate(train_step, 6144, 9)
            cases.append({"name": f"{name}_train_b6144", "threads": n, "samples_per_s": r})
        if n == 1:
            for name, sizes in NETS.items():
                net = mlp(sizes)
                x1 = torch.randn(1, sizes[0])
                with torch.no_grad():
                    def hundred():
                        for _ in range(100):
                            net(x1)
                    r = median_rate(hundred, 100, 15)
                cases.append({"name": f"{name}_forward_b1", "threads": 1, "samples_per_s": r})
    print(json.dumps({"torch": torch.__version__, "cases": cases}))


if __name__ == "__main__":
    main()
