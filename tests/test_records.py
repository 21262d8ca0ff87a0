"""Typed records: a JSON artifact round-trips through its dataclass, and a missing field, an older
schema or a damaged file is a one-line error naming the stage to rerun."""

import json

import pytest

from common.errors import UserError
from common.records import from_json_data, read_record_file, to_json_data, write_record
from irl.pipeline.schemas import EvaluationRecord, HistoryRecord, MixtureRecord, Scores, StyleScores

EXPERT = Scores(
    success_rate=1.0, success_ci95=[0.5, 1.0], mean_return=-2.0, return_ci95=[-3.0, -1.0], episodes=2
)


def _evaluation():
    return EvaluationRecord(
        episodes=2, seed=0, mu_expert_demos=[0.5], components=["success"], style="none",
        policies={"expert": EXPERT}, wall_s=0.1,
    )  # fmt: skip


def test_scores_write_only_the_parts_they_have_and_read_back_typed():
    style = StyleScores(
        style="avoid", violation_rate=0.5, violation_ci95=[0.1, 0.9], mean_violating_steps=1.0
    )
    split = Scores(**{**to_json_data(EXPERT), "style": style, "goals": {"unseen": EXPERT}, "kind": "bc"})
    data = to_json_data(split)
    assert set(data) == {*to_json_data(EXPERT), "style", "goals", "kind"}  # no None or empty part written
    assert "min_clearance" not in data["style"] and set(data["goals"]["unseen"]) == set(to_json_data(EXPERT))
    back = from_json_data(Scores, data, "here")
    assert back == split and back.goals["unseen"].success_rate == 1.0 and back.violation_rate == 0.5


def test_a_record_round_trips_with_its_schema_version(tmp_path):
    path = tmp_path / "evaluation.json"
    write_record(path, _evaluation())
    data = json.loads(path.read_text())
    assert next(iter(data)) == "schema_version" and data["schema_version"] == EvaluationRecord.SCHEMA
    assert read_record_file(EvaluationRecord, path, "evaluation", "evaluate") == _evaluation()


def test_a_json_key_other_than_the_field_name():
    mixture = MixtureRecord(
        over="x", indices=[1, 2], lam=[0.25, 0.75], mu=[], distance_to_expert=0, relative_distance=0
    )
    data = to_json_data(mixture)
    assert data["lambda"] == [0.25, 0.75] and "lam" not in data
    assert from_json_data(MixtureRecord, data, "here") == mixture


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("policies"), "lacks 'policies'"),
        (lambda d: d.update(schema_version=0), "schema_version 1"),
        (lambda d: d.pop("schema_version"), "schema_version 1"),
    ],
)
def test_a_missing_field_or_another_schema_names_the_stage(tmp_path, change, message):
    data = to_json_data(_evaluation())
    change(data)
    path = tmp_path / "evaluation.json"
    path.write_text(json.dumps(data))
    with pytest.raises(UserError, match=message) as caught:
        read_record_file(EvaluationRecord, path, "evaluation", "evaluate")
    assert "rerun `irl evaluate --force`" in str(caught.value)


def test_nested_records_are_typed(tmp_path):
    path = tmp_path / "h.json"
    path.write_text(json.dumps({"schema_version": HistoryRecord.SCHEMA, "method": "x"}))
    with pytest.raises(UserError, match="lacks"):
        read_record_file(HistoryRecord, path, "IRL history", "learn")
