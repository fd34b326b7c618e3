"""Real-data reconstruction (in-sample): mean rotation and geodesic RMSE per clip and input for folders of BVH clips.

Usage::

    ./dev bench reconstruction ../shared/mocap/cmu --skip-frames 1
    ./dev bench reconstruction ../shared/mocap/hdm05/bvh --by-action
    ./dev bench reconstruction ../shared/mocap/cmu --skip-frames 1 --representation rotation_vector

Each folder (or, with ``--by-action``, each HDM05 action ``HDM_<actor>_<action>_<take>``
found in it) is one group of clips of one action by several performers. Clips are read
with ``core.bvh`` (raw BVH channels, Euler angles unwrapped by the experiment).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from core import bvh, experiment, signals  # noqa: E402

HDM05_NAME = re.compile(r"HDM_(?P<actor>[a-z]+)_(?P<action>.+)_(?P<take>\d+)_\d+$")


def find_groups(folders, by_action: bool) -> dict[str, list[Path]]:
    groups = defaultdict(list)
    for folder in map(Path, folders):
        files = sorted(folder.glob("*.bvh")) if folder.is_dir() else [folder]
        for path in files:
            match = HDM05_NAME.match(path.stem) if by_action else None
            groups[f"{folder.name}:{match['action']}" if match else folder.name].append(path)
    return dict(groups)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", help="folders of BVH files (or BVH files)")
    parser.add_argument("--by-action", action="store_true", help="group HDM05 files by action name")
    parser.add_argument("--skip-frames", type=int, default=0, help="leading frames to drop (CMU: 1, a T-pose)")
    parser.add_argument("--inputs", default="median,average,pose_distance,sine")
    parser.add_argument("--order", default="auto", help="'auto' or a fixed order per block")
    parser.add_argument("--horizon", default="auto")
    parser.add_argument("--method", default="moesp", choices=experiment.METHODS)
    parser.add_argument("--blocks", default="auto", choices=("auto", "none"))
    parser.add_argument("--normalize", default="none", choices=signals.NORMALIZATIONS)
    parser.add_argument("--exclude-root", action="store_true")
    parser.add_argument("--references-exclude-clip", action="store_true",
                        help="group inputs from the other clips only (the model is still fitted to the clip)")
    parser.add_argument("--representation", default="euler", choices=signals.REPRESENTATIONS)
    args = parser.parse_args(argv)
    as_int = lambda text: text if text == "auto" else int(text)  # noqa: E731
    for group_name, paths in find_groups(args.folders, args.by_action).items():
        group = [bvh.read_bvh(p, skip_frames=args.skip_frames) for p in paths]
        started = time.perf_counter()
        result = experiment.run(group, inputs=args.inputs.split(","), order=as_int(args.order),
                                horizon=as_int(args.horizon), method=args.method, blocks=args.blocks,
                                normalize=args.normalize, exclude_root=args.exclude_root,
                                references_exclude_clip=args.references_exclude_clip,
                                representation=args.representation)
        seconds = time.perf_counter() - started
        orders = {kind: np.mean([result.get(c, kind).order for c in result.clips]) for kind in result.settings.inputs}
        print(f"\n{group_name}: {len(group)} clips ({', '.join(str(c.n_frames) for c in group)} frames), "
              f"medoid {result.medoid}, {seconds:.1f} s")
        print(result.format_table())
        geodesic = {kind: np.mean([result.get(c, kind).geodesic_rmse_deg for c in result.clips])
                    for kind in result.settings.inputs}
        print("mean geodesic".ljust(12) + "".join(f"{geodesic[k]:>14.3f}°" for k in result.settings.inputs))
        print("mean total order".ljust(12) + "".join(f"{orders[k]:>15.1f}" for k in result.settings.inputs))
        unstable = [(c, k) for (c, k), r in result.results.items() if not r.stable]
        if unstable:
            print(f"unstable models: {unstable}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
