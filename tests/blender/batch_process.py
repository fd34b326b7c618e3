"""scripts/motion_lds_batch.py as its own process with the test profile, its inputs checked untouched."""

import os
import sys
from pathlib import Path

from tests.untouched import RECORD_FILE, run_untouched

REPO_ROOT = Path(__file__).resolve().parents[2]
SCRIPT = REPO_ROOT / "scripts" / "motion_lds_batch.py"
RECORD = RECORD_FILE  # the output folder's record of what Motion LDS wrote


def run_batch(arguments, profile, timeout=300):
    """The batch with ``arguments`` under the temporary Blender profile ``profile``; the completed process."""
    environment = dict(os.environ, BLENDER_USER_RESOURCES=str(profile))
    return run_untouched([sys.executable, SCRIPT], arguments, capture_output=True, text=True, env=environment,
                         timeout=timeout, cwd=REPO_ROOT)
