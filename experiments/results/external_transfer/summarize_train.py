"""Tables of the train: cells of experiments/gpu/external_transfer.sh, from their files.

    python3 experiments/results/external_transfer/summarize_train.py [ROBOT]

Per cell: card (card.txt), training env steps and training time (metrics.jsonl's last row;
time.txt's wall time of the train command, compilation included), final training success
(mean of the last 10 iterations' episode/success), and success / SPL with the 95% interval
of each eval JSON. Then per noise the mean over the seeds that finished, the transfer loss
(kinematic minus MJX on the lab's robot, kinematic minus MJX on our model) and the fraction
of the base's loss to the lab's robot that the fitted model recovers:
(loss_base - loss_fitted) / loss_base.
"""

import json
import pathlib
import sys

HERE = pathlib.Path(__file__).resolve().parent
ROBOT = sys.argv[1] if len(sys.argv) > 1 else "a1"
EVALS = ("kinematic", "ours", "external")


def cells():
    out = []
    for d in sorted(HERE.glob(f"{ROBOT}_*_s*")):
        if not (d / "eval_external.json").is_file():
            continue
        noise, seed = d.name[len(ROBOT) + 1 :].rsplit("_s", 1)
        rows = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines() if x]
        last = rows[-1]
        tail = rows[-10:]
        times = (
            dict(kv.split("=") for kv in (d / "time.txt").read_text().split())
            if (d / "time.txt").is_file()
            else {}
        )
        cell = dict(
            name=d.name,
            noise=noise,
            seed=int(seed),
            card=(d / "card.txt").read_text().strip() if (d / "card.txt").is_file() else "?",
            steps=last["step"],
            iterations=last["iteration"],
            train_time=last["time"],
            train_wall=float(times.get("trained_s", "nan")),
            train_success=sum(r["episode/success"] for r in tail) / len(tail),
        )
        for e in EVALS:
            m = json.loads((d / f"eval_{e}.json").read_text())
            cell[e] = {
                k: (m["metrics"][k]["mean"], *m["metrics"][k]["ci95"]) for k in ("success", "spl")
            }
            cell[e]["n"] = m["metrics"]["success"]["n"]
            cell[e]["fell"] = m["metrics"].get("fell", {}).get("mean", float("nan"))
        out.append(cell)
    return out


def f(v):
    return f"{v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}]"


def main():
    cs = cells()
    print(
        "| cell | card | env steps (iterations) | train time s (wall of the train command) "
        "| train success (last 10 it.) | kinematic success | kinematic SPL "
        "| MJX ours success | MJX ours SPL | MJX lab's A1 success | MJX lab's A1 SPL "
        "| fell ours / lab's |"
    )
    print("|" + "---|" * 12)
    for c in cs:
        print(
            f"| `{c['name']}` | {c['card']} | {c['steps']:,} ({c['iterations']}) "
            f"| {c['train_time']:.0f} ({c['train_wall']:.0f}) | {c['train_success']:.3f} | "
            + " | ".join(f(c[e][k]) for e in EVALS for k in ("success", "spl"))
            + f" | {c['ours']['fell']:.3f} / {c['external']['fell']:.3f} |"
        )
    print()
    print(
        "| noise | seeds | kinematic success / SPL | ours success / SPL | lab's success / SPL "
        "| loss to lab's: success / SPL | loss to ours: success / SPL |"
    )
    print("|---|---|---|---|---|---|---|")
    means = {}
    paired = {c["seed"] for c in cs if c["noise"] == "base"} & {
        c["seed"] for c in cs if c["noise"] == "fitted"
    }
    unpaired = [c["name"] for c in cs if c["seed"] not in paired]
    if unpaired:
        print(f"(means over the paired seeds {sorted(paired)} only; left out: {unpaired})")
        print()
    for noise in ("base", "fitted"):
        g = [c for c in cs if c["noise"] == noise and (not paired or c["seed"] in paired)]
        if not g:
            continue
        m = {e: {k: sum(c[e][k][0] for c in g) / len(g) for k in ("success", "spl")} for e in EVALS}
        loss_ext = {k: m["kinematic"][k] - m["external"][k] for k in ("success", "spl")}
        loss_ours = {k: m["kinematic"][k] - m["ours"][k] for k in ("success", "spl")}
        means[noise] = dict(m=m, ext=loss_ext, ours=loss_ours, seeds=sorted(c["seed"] for c in g))
        print(
            f"| {noise} | {','.join(map(str, means[noise]['seeds']))} | "
            + " | ".join(f"{m[e]['success']:.3f} / {m[e]['spl']:.3f}" for e in EVALS)
            + f" | {loss_ext['success']:.3f} / {loss_ext['spl']:.3f}"
            f" | {loss_ours['success']:.3f} / {loss_ours['spl']:.3f} |"
        )
    print()
    if "base" in means and "fitted" in means:
        print("Fraction of the base's loss (kinematic -> lab's A1) that the fitted model recovers,")
        print("(loss_base - loss_fitted) / loss_base, over the same seeds only:")
        both = sorted(set(means["base"]["seeds"]) & set(means["fitted"]["seeds"]))
        for seed in both + ["mean"]:
            for k in ("success", "spl"):
                if seed == "mean":
                    lb = means["base"]["ext"][k] if means["base"]["seeds"] == both else None
                    lf = means["fitted"]["ext"][k] if means["fitted"]["seeds"] == both else None
                    if lb is None or lf is None:
                        continue
                else:
                    b = next(c for c in cs if c["noise"] == "base" and c["seed"] == seed)
                    fi = next(c for c in cs if c["noise"] == "fitted" and c["seed"] == seed)
                    lb = b["kinematic"][k][0] - b["external"][k][0]
                    lf = fi["kinematic"][k][0] - fi["external"][k][0]
                frac = (lb - lf) / lb if lb else float("nan")
                print(
                    f"- seed {seed}, {k}: base loss {lb:.3f}, fitted loss {lf:.3f}, "
                    f"recovered {frac:.2f}"
                )
        print()
        print("Same against the absolute lab's-robot numbers (fitted minus base on the lab's A1):")
        for k in ("success", "spl"):
            d = means["fitted"]["m"]["external"][k] - means["base"]["m"]["external"][k]
            print(f"- {k}: {d:+.3f}")


if __name__ == "__main__":
    main()
