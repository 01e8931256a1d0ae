"""Render the small grasp-data fixture set used by tests/perception/test_grasp_training.py and test_shipped_grasp_net.py.

    /work/venv/bin/python scripts/make_grasp_fixtures.py [OUT]   (default tests/fixtures/grasp_data)

Same generator as the training data (perception.training.grasp_data), with its own seed
and the depth noise off, so the depth files compress to a few kilobytes.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from perception.training.grasp_data import GeneratorParams, generate_dataset

FIXTURE_PARAMS = GeneratorParams(n_train=3, n_val=1, n_test=2, seed=7, depth_noise=False)


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "grasp_data"
    manifest = generate_dataset(out, FIXTURE_PARAMS)
    (out / "plan.json").unlink(missing_ok=True)
    print(f"wrote {out}: {json.dumps(manifest['counts'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
