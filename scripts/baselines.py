#!/usr/bin/python3
"""Off-the-shelf classifiers on a wentwrong data set, for docs.

scikit-learn's RandomForest (300 trees) and GaussianNB on each episode's
numeric series flattened (every step's values in column order, episodes
padded with their last step to the longest), episode accuracy mean and
standard deviation over splits. The splits are either those of a
`wentwrong eval` run (--results REPORT/results.json: its test_ids, so the
figures sit beside the engines' on the very same test episodes) or
scikit-learn's own train_test_split(test_size=0.2, random_state=s) for
s = 0 .. --splits - 1 over the episodes in manifest order.

Installs Debian's python3-sklearn through scripts/install-deps.sh
--baselines when it is missing, so it runs under Debian's /usr/bin/python3
(another python3 on PATH does not see Debian's packages). A check for
docs, not a test.

Usage: scripts/baselines.py --data DATA_DIR [--results results.json]
       [--splits 10]
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys


def ensure_sklearn():
    try:
        import sklearn  # noqa: F401
    except ImportError:
        here = pathlib.Path(__file__).resolve().parent
        subprocess.run([str(here / "install-deps.sh"), "--baselines"],
                       check=True)
        if sys.executable != "/usr/bin/python3":
            os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)


def read_dataset(folder):
    folder = pathlib.Path(folder)
    info = json.loads((folder / "dataset.json").read_text())
    names = info.get("numeric_names", [])
    if not names:
        sys.exit(f"{folder}: no numeric columns (a generic data set is needed)")
    episodes = []
    for line in (folder / "manifest.jsonl").read_text().splitlines():
        if not line.strip():
            continue
        entry = json.loads(line)
        path = folder / entry.get("file", f"episodes/{entry['id']}.jsonl")
        rows = []
        for step in path.read_text().splitlines():
            if not step.strip():
                continue
            s = json.loads(step)
            numeric = s["observation"]["generic"]["numeric"]
            rows.append([float(numeric.get(n, 0.0)) for n in names])
        episodes.append((entry["id"], entry["cause"], rows))
    return episodes


def flatten(episodes):
    longest = max(len(rows) for _, _, rows in episodes)
    x = []
    for _, _, rows in episodes:
        padded = rows + [rows[-1]] * (longest - len(rows))
        x.append([v for row in padded for v in row])
    return x


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--results")
    parser.add_argument("--splits", type=int, default=10)
    args = parser.parse_args()
    ensure_sklearn()
    import numpy as np
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.model_selection import train_test_split
    from sklearn.naive_bayes import GaussianNB

    episodes = read_dataset(args.data)
    ids = [e[0] for e in episodes]
    x = np.array(flatten(episodes))
    y = np.array([e[1] for e in episodes])
    index = {i: k for k, i in enumerate(ids)}
    if args.results:
        test_ids = json.loads(pathlib.Path(args.results).read_text())["test_ids"]
        splits = []
        for test in test_ids:
            t = sorted(index[i] for i in test)
            splits.append(([k for k in range(len(ids)) if k not in set(t)], t))
        where = f"the {len(splits)} splits of {args.results}"
    else:
        splits = []
        for s in range(args.splits):
            tr, te = train_test_split(np.arange(len(ids)), test_size=0.2,
                                      random_state=s)
            splits.append((list(tr), list(te)))
        where = f"train_test_split(test_size=0.2, random_state=0..{args.splits - 1})"
    models = {
        "RandomForest (300 trees)":
            lambda: RandomForestClassifier(n_estimators=300, random_state=0),
        "GaussianNB": GaussianNB,
    }
    print(f"{os.path.basename(os.path.normpath(args.data))}: {len(ids)} "
          f"episodes, {x.shape[1]} numbers each, {where}")
    for name, make in models.items():
        acc = []
        for train, test in splits:
            model = make().fit(x[train], y[train])
            acc.append(float(np.mean(model.predict(x[test]) == y[test])))
        print(f"  {name:26s} {np.mean(acc):.3f} ± {np.std(acc, ddof=1):.3f}")


if __name__ == "__main__":
    main()
