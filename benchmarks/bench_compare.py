"""One benchmark script against two commits, in one run on one machine.

    python benchmarks/bench_compare.py --base REV [--head REV] [--rounds 1] -- SCRIPT [ARGS...]

Speed is compared old against new in the same run (a shared machine drifts
between runs). The script (taken from this checkout) runs once per commit to
fill that commit's Taichi kernel cache (untimed output discarded), then
`--rounds` times per commit, alternating base and head, each in a fresh
process whose `taichirod` is that commit's (`PYTHONPATH`; a commit with the
package under src/ is found there). Both outputs are printed in full, each
under a header naming the commit; the script's own tables say what it
measured. `--head` defaults to the working tree as it is (uncommitted
changes included).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def package_root(tree: Path) -> Path:
    """The folder to put on PYTHONPATH so that `import taichirod` is this tree's."""
    return tree / "src" if (tree / "src" / "taichirod").is_dir() else tree


def checkout(rev: str, where: Path) -> Path:
    """A detached worktree of `rev` in `where` (removed by the caller)."""
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(where), rev], check=True)
    return where


def run(script: Path, args: list[str], tree: Path, cache: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(package_root(tree)), TAICHIROD_CACHE=str(cache))
    out = subprocess.run([sys.executable, str(script), *args], cwd=ROOT, env=env, capture_output=True, text=True)
    text = out.stdout + (f"\n[stderr]\n{out.stderr[-2000:]}" if out.returncode else "")
    return f"{text}\n(exit {out.returncode})"


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        print("bench_compare: expected `-- SCRIPT [ARGS...]` after the options", file=sys.stderr)
        return 2
    cut = argv.index("--")
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", required=True, help="the old commit (any git revision)")
    ap.add_argument("--head", default=None, help="the new commit (default: this working tree)")
    ap.add_argument("--rounds", type=int, default=1, help="timed runs per commit, alternating (default 1)")
    opts = ap.parse_args(argv[:cut])
    script, args = ROOT / argv[cut + 1], argv[cut + 2:]
    with tempfile.TemporaryDirectory(prefix="bench-compare-") as tmp:
        tmp = Path(tmp)
        trees = {"base " + opts.base: checkout(opts.base, tmp / "base")}
        trees["head " + (opts.head or "(working tree)")] = checkout(opts.head, tmp / "head") if opts.head else ROOT
        try:
            caches = {name: tmp / f"cache{k}" for k, name in enumerate(trees)}
            for name, tree in trees.items():          # fill each commit's kernel cache
                run(script, args, tree, caches[name])
            for r in range(opts.rounds):
                for name, tree in trees.items():
                    print(f"## {name} — {script.name} {' '.join(args)} (round {r + 1})\n", flush=True)
                    print(run(script, args, tree, caches[name]), flush=True)
        finally:
            for tree in trees.values():
                if tree != ROOT:
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
