"""The stages of sketch-based extraction and the configuration fields that replaced their literals."""

import dataclasses

import pytest

from plausible.pipeline.catalogue import extraction as se
from plausible.pipeline.catalogue.config import CatalogueConfig

# (part, field, the literal it replaced in extract_object): the defaults must keep behaviour unchanged.
FORMER_LITERALS = [
    ("strokes", "stable_step_divisor", 3.0),
    ("strokes", "min_lifted_points", 4),
    ("selection", "roi_snap_pad_px", 2),
    ("selection", "plane_window_divisor", 2),
    ("reflection", "normal_neighbours", 16),
    ("reflection", "stroke_surface_m", 0.005),
    ("reflection", "min_surface_points", 3),
    ("reflection", "min_view_weight", 0.05),
    ("support", "normal_neighbours", 16),
    ("closure", "min_samples", 100),
    ("closure", "max_samples", 200000),
]


@pytest.mark.parametrize("part, name, literal", FORMER_LITERALS)
def test_a_former_literal_is_a_config_field_with_its_value(part, name, literal):
    c = CatalogueConfig()
    value = getattr(getattr(c, part), name)
    assert value == literal and type(value) is type(literal)


@pytest.mark.parametrize("part, name, literal", FORMER_LITERALS)
def test_a_former_literal_reaches_the_dict_and_the_digest(part, name, literal):
    c = CatalogueConfig()
    changed = dataclasses.replace(c, **{part: dataclasses.replace(getattr(c, part), **{name: literal * 2})})
    assert c.to_dict()[part][name] == literal
    assert CatalogueConfig.from_dict(changed.to_dict()) == changed
    assert changed.digest() != c.digest()


def test_a_dict_written_before_the_fields_existed_reads_as_the_defaults():
    d = CatalogueConfig().to_dict()
    for part, name, _ in FORMER_LITERALS:
        del d[part][name]
    assert CatalogueConfig.from_dict(d) == CatalogueConfig()


def test_the_stages_run_in_order_and_time_into_the_recorded_keys():
    names = [stage.__name__ for _, stage in se.STAGES]
    assert names[0] == "_keep_strokes_inside_image" and names[-1] == "_add_closure"
    assert len(set(names)) == len(names)
    keys = list(dict.fromkeys(key for key, _ in se.STAGES))
    assert keys == ["prepare", "strokes", "selection", "reflection", "support", "mls", "mesh", "closure"]
