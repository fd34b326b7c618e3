"""The README demo: a built-in sample group through Blender, the batch script and the sheet.

``./dev demo`` runs this with the bpy module. It generates the sample group (four
performers of different proportions, cadence and style, each with a periodic walk and
a non-periodic push; no downloaded data), then for each action runs
``scripts/motion_lds_batch.py`` — which imports the BVH files with Blender's importer,
identifies the paper's four inputs, evaluates them both ways (reconstruction, the paper's
in-sample protocol, and generation of each held-out performer beside the no-model
baselines) and writes reports, figures, a .blend and the rendered comparison sheet — and
prints where everything is.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from core import synthetic  # noqa: E402  (numpy only: no scipy needed to write the samples)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO_ROOT / "out" / "demo"), help="folder for samples and results")
    parser.add_argument("--actions", default="walk,push", help="comma-separated: walk, push, lift")
    parser.add_argument("--performers", type=int, default=4)
    parser.add_argument("--every", type=int, default=30, help="frames between poses on the sheet")
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    started = time.perf_counter()
    actions = [a.strip() for a in args.actions.split(",") if a.strip()]
    paths = synthetic.write_sample_group(out / "samples", actions=actions, n_performers=args.performers, seed=0)
    print(f"sample group: {len(paths)} BVH files in {out / 'samples'}", flush=True)
    for action in actions:
        files = [p for p in paths if Path(p).name.startswith(f"{action}_")]
        command = [sys.executable, str(REPO_ROOT / "scripts" / "motion_lds_batch.py"), "--bvh", *files,
                   "--out", str(out / action), "--name", action, "--sheet", "--every", str(args.every),
                   "--evaluate", "reconstruction,generation"]
        print(f"\n=== {action}: {' '.join(Path(c).name if c.startswith('/') else c for c in command[1:])}",
              flush=True)
        status = subprocess.run(command).returncode
        if status != 0:
            print(f"demo: the batch for '{action}' failed (exit {status})", file=sys.stderr)
            return status
    print(f"\nDone in {time.perf_counter() - started:.0f} s. Outputs:")
    for action in actions:
        folder = out / action
        print(f"  {folder}/")
        for name in ("report.json", "report.csv", "rmse.svg", "inputs.svg", "sheet.png", "result.blend"):
            print(f"    {name}{'' if (folder / name).exists() else '  (missing)'}")
    print("Open result.blend in Blender to compare the clips side by side (rows: original, each input's "
          "reconstruction, then each input's held-out generation).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
