"""The pose job on a realistic capture: a finite table with the floor beyond it, no extrinsics given.

The world frame must land on the table (not the floor), and each row must say how sure its
instance's place is and how much of the depth on the table the estimate explains.
"""

import json

import numpy as np
import pytest

from plausible.io import read_estimates
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.generate.cuboids import GeneratorConfig, generate
from plausible.pipeline.geometry.transforms import invert_transform, make_transform
from plausible.schemas import estimates as S


@pytest.fixture(scope="module")
def realistic(tmp_path_factory):
    root = tmp_path_factory.mktemp("realistic") / "touching"
    cfg = GeneratorConfig(
        scenes_per_category=1, categories=("touching",), seed=3, profile="realistic", extrinsics=False
    )
    return generate(root, cfg, progress=False)


def test_no_extrinsics_finds_the_table_and_reports_confidence_and_explained_share(realistic, tmp_path):
    config = estimate_poses.build_config("pipf", 0, 16, 4)
    estimate_poses.run(str(realistic), str(tmp_path / "out"), config, serial=True, progress=False)
    table = read_estimates(tmp_path / "out", ok_only=True)
    rows = table.to_pylist()
    assert rows and all(r[S.PLANE_ESTIMATED] for r in rows)
    assert all(0.0 <= r[S.EXPLAINED_SHARE] <= 1.0 for r in rows)
    assert all(0.5 <= r[S.CONFIDENCE] <= 1.0 and r[S.MARGIN] >= 0.0 for r in rows)
    # every estimated box rests on the true table (not 0.7 m lower, on the floor)
    cam = json.loads((realistic / "dataset_info.json").read_text())["scenes"]["1"]["camera"]
    T_cam_world = make_transform(np.reshape(cam["cam_R_w2c_true"], (3, 3)), np.array(cam["cam_t_w2c_true"]) / 1000)
    T_world_cam = invert_transform(T_cam_world)
    for r in rows:
        centre_world = T_world_cam[:3, :3] @ (np.array(r[S.T_M2C_MM]) / 1000) + T_world_cam[:3, 3]
        assert 0.0 < centre_world[2] < 0.2, centre_world
