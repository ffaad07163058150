import pytest

from plausible.pipeline.config_overrides import ConfigError, with_overrides
from plausible.pipeline.pose.config import EstimatorConfig


def test_nested_overrides_change_only_what_they_name():
    base = EstimatorConfig()
    cfg = with_overrides(base, {"filter": {"n_particles": 12, "sigma_pos_m": 1}, "physics": {"max_time_s": 0.5}})
    assert cfg.filter.n_particles == 12 and cfg.filter.sigma_pos_m == 1.0 and isinstance(cfg.filter.sigma_pos_m, float)
    assert cfg.physics.max_time_s == 0.5
    assert cfg.likelihood == base.likelihood and cfg.filter.anneal == base.filter.anneal
    assert base.filter.n_particles == 64  # the defaults are untouched


def test_the_search_stages_are_overridden_by_concept_the_trackers_apart():
    base = EstimatorConfig()
    cfg = with_overrides(base, {"sweep": {"polish": {"rounds": 2}}, "sequence": {"refinement": {"step_m": 0.002}}})
    assert cfg.sweep.polish.rounds == 2 and cfg.sweep.keep == base.sweep.keep
    assert cfg.sequence.refinement.step_m == 0.002 and cfg.refinement == base.refinement
    assert cfg.sequence.sweep == base.sequence.sweep and cfg.proposals == base.proposals


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"filter": {"n_particle": 3}}, "filter.n_particle: unknown field"),
        ({"filtre": {}}, "filtre: unknown field"),
        ({"filter": {"n_particles": 2.5}}, "filter.n_particles: expected an integer"),
        ({"filter": {"project": "yes"}}, "filter.project: expected true or false"),
        ({"physics": {"max_time_s": "1"}}, "physics.max_time_s: expected a number"),
        ({"filter": 3}, "filter: expected an object"),
    ],
)
def test_bad_overrides_name_the_field(overrides, message):
    with pytest.raises(ConfigError, match=message.replace(".", r"\.")):
        with_overrides(EstimatorConfig(), overrides)


def test_optional_fields_take_null_and_tuples_come_back_as_tuples():
    from plausible.pipeline.catalogue.config import CatalogueConfig

    c = CatalogueConfig()
    optional = [
        (part, f.name)
        for part in ("mesh", "selection", "reflection", "support", "closure", "strokes", "mls")
        for f in __import__("dataclasses").fields(getattr(c, part))
        if "None" in str(f.type)
    ]
    for part, name in optional:
        changed = with_overrides(c, {part: {name: None}})
        assert getattr(getattr(changed, part), name) is None
    assert CatalogueConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ConfigError, match=r"mesh\.voxel_mm: unknown field"):
        CatalogueConfig.from_dict({"mesh": {"voxel_mm": 2}})


def test_fields_moved_by_the_split_by_concept_are_read_in_their_new_places():
    from plausible.pipeline.pose.config import EstimatorConfig, renamed_overrides

    old = {"filter": {"n_particles": 12, "refine_iterations": 0, "sweep_polish": 2, "segment_prob": 0.0}}
    old["sequence"] = {"moved_m": 0.02, "sweep_keep": 1}
    new, found = renamed_overrides(old)
    assert sorted(old for old, _ in found) == sorted(
        [
            "filter.refine_iterations",
            "filter.sweep_polish",
            "filter.segment_prob",
            "sequence.moved_m",
            "sequence.sweep_keep",
        ]
    )
    assert ("filter.sweep_polish", "sweep.polish.rounds") in found
    assert old["filter"]["refine_iterations"] == 0  # the input is not changed
    cfg = with_overrides(EstimatorConfig(), new)
    assert cfg.filter.n_particles == 12 and cfg.refinement.rounds == 0 and cfg.sweep.polish.rounds == 2
    assert cfg.proposals.segment_prob == 0.0 and cfg.sequence.moved.position_m == 0.02 and cfg.sequence.sweep.keep == 1
    assert renamed_overrides({"filter": {"n_particles": 3}}) == ({"filter": {"n_particles": 3}}, [])
    # a new place that is no object: the old field stays, for the overrides to name
    assert renamed_overrides({"filter": {"sweeps": 2}, "sweep": 5}) == ({"filter": {"sweeps": 2}, "sweep": 5}, [])


def test_an_earlier_run_json_still_gives_its_configuration(tmp_path):
    import json

    from plausible.jobs.evaluate.search_gap import run_config

    (tmp_path / "run.json").write_text(json.dumps({"config": {"filter": {"refine_iterations": 5, "sweeps": 0}}}))
    cfg = run_config(tmp_path)
    assert cfg.refinement.rounds == 5 and cfg.sweep.sweeps == 0


def test_a_config_file_with_old_names_is_read_with_a_warning_naming_both(tmp_path, caplog, monkeypatch):
    import json
    import logging

    from plausible.jobs.common.config_file import apply_config_file
    from plausible.pipeline.pose.config import renamed_overrides

    f = tmp_path / "old.json"
    f.write_text(json.dumps({"filter": {"refine_iterations": 0}}))
    # a job run earlier in this process may have set up the console (logger "plausible" not
    # propagating to the root, where caplog listens): hand the message to caplog either way
    monkeypatch.setattr(logging.getLogger("plausible"), "propagate", True)
    with caplog.at_level(logging.WARNING):
        cfg = apply_config_file(EstimatorConfig(), f, renamed=renamed_overrides)
    assert cfg.refinement.rounds == 0
    assert "filter.refine_iterations is now refinement.rounds" in caplog.text and str(f) in caplog.text
    with pytest.raises(ConfigError, match="refine_iterations: unknown field"):
        apply_config_file(EstimatorConfig(), f)  # without the renaming: an unknown field, as any other
