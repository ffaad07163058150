"""The catalogue configuration: round trip through a dict, digests, and values it refuses."""

import dataclasses

import pytest

from plausible.pipeline.catalogue.config import CatalogueConfig, MeshConfig


def test_a_config_survives_a_round_trip_and_its_digest_names_it():
    c = CatalogueConfig()
    changed = dataclasses.replace(c, mesh=MeshConfig(cavity_depth_m=None))
    assert CatalogueConfig.from_dict(c.to_dict()) == c
    assert CatalogueConfig.from_dict(changed.to_dict()) == changed
    assert changed.digest() != c.digest()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"solid": "voxels"}, "mesh.solid"),
        ({"cavity_depth_m": 0.0}, "mesh.cavity_depth_m"),
        ({"cavity_depth_m": -0.002}, "mesh.cavity_depth_m"),
    ],
)
def test_a_mesh_config_refuses_values_it_cannot_use(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MeshConfig(**kwargs)
