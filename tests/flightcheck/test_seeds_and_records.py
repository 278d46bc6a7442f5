"""Run seeds (independent planner, wind and gust streams) and the typed batch records (format 3, reading 1 and 2)."""

import json

import numpy as np
import pytest

from flightcheck.batch import FunctionRecord, ResultStore, RunRecord, record_from_dict
from flightcheck.seeds import RunSeeds, run_seed, seed_doc, wind_seeds
from planner.errors import InputError


def test_check_seeds_keep_the_planner_stream_and_split_off_wind_and_gusts():
    seeds = RunSeeds.of_check(7)
    planner = np.random.default_rng(seeds.planner).random(8)
    assert np.array_equal(planner, np.random.default_rng(7).random(8))  # `plan --seed 7` replays the plan
    gusts = np.random.default_rng(seeds.gusts).random(8)
    wind = np.random.default_rng(seeds.wind).random(8)
    assert not np.array_equal(gusts, planner) and not np.array_equal(wind, gusts)
    again = RunSeeds.of_check(7)
    assert np.array_equal(np.random.default_rng(again.gusts).random(8), gusts)


def test_spawned_children_are_those_of_spawn_and_leave_the_sequence_as_it_was():
    from planner.seeding import spawned

    ss = np.random.SeedSequence(11)
    kids = spawned(ss, 3)
    assert ss.n_children_spawned == 0 and [k.spawn_key for k in spawned(ss, 3)] == [k.spawn_key for k in kids]
    assert [k.generate_state(2).tolist() for k in kids] == [k.generate_state(2).tolist()
                                                            for k in np.random.SeedSequence(11).spawn(3)]
    ss.spawn(1)  # a sequence that has spawned before goes on from there, as spawn would
    assert spawned(ss, 1)[0].spawn_key == (1,)


def test_batch_wind_samples_have_their_own_wind_and_gust_streams():
    a, b = wind_seeds(1, "paper-case1", "schho", 0, 0), wind_seeds(1, "paper-case1", "schho", 0, 1)
    assert a.planner == b.planner == run_seed(1, "paper-case1", "schho", 0)
    draws = {tuple(np.random.default_rng(ss).random(4)) for ss in (a.wind, a.gusts, b.wind, b.gusts)}
    assert len(draws) == 4
    assert tuple(np.random.default_rng(wind_seeds(1, "paper-case1", "schho", 0, 0).gusts).random(4)) in draws


def test_a_seed_must_be_a_non_negative_integer():
    with pytest.raises(InputError, match="seed"):
        RunSeeds.of_check(-1)


FORMAT1_FUNCTION_LINE = {
    "key": ["sphere", 5, "plain", "hho", 0], "function": "sphere", "dim": 5, "variant": "plain",
    "algorithm": "hho", "run": 0, "seed": [0, 0, 5, 0, 0], "cost": 1e-6, "nfev": 233, "nit": 20, "time": 0.01,
    "history": [1.0, 1e-6], "history_nfev": [10, 233],
}


def test_records_round_trip_and_format_1_lines_still_read(tmp_path):
    old = record_from_dict(FORMAT1_FUNCTION_LINE, "functions")
    assert isinstance(old, FunctionRecord) and old.key == ("sphere", 5, "plain", "hho", 0)
    doc = old.to_dict()
    assert doc["format"] == 3 and doc["key"] == FORMAT1_FUNCTION_LINE["key"]
    assert record_from_dict(json.loads(json.dumps(doc)), "functions") == old
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(FORMAT1_FUNCTION_LINE) + "\n" + json.dumps(doc) + "\n")
    assert ResultStore(path, "functions").load() == [old, old]


def test_an_unknown_field_or_a_newer_format_is_an_error_naming_the_place():
    with pytest.raises(InputError, match="unknown record field.*colour"):
        record_from_dict({**FORMAT1_FUNCTION_LINE, "colour": "red"}, "functions", "x.jsonl: line 3")
    with pytest.raises(InputError, match="newer"):
        record_from_dict({**FORMAT1_FUNCTION_LINE, "format": 99}, "functions")
    with pytest.raises(InputError, match="unknown record field.*for a paths batch"):
        record_from_dict(FORMAT1_FUNCTION_LINE, "paths")


def test_a_format_1_path_record_drops_the_old_flight_seed():
    line = {"key": ["c", "pso", 0, "paper", 0], "scenario": "c", "algorithm": "pso", "run": 0, "protocol": "paper",
            "seed": 5, "pop_size": 30, "iterations": 200, "max_nfev": None, "cost": 0.6, "feasible": True,
            "n_violations": 0, "violation": None, "nfev": 100, "nit": 10, "time": 0.1, "peak_mem_bytes": None,
            "length": 1300.0, "avg_height": 60.0, "terms": [1, 0.3, 0.1], "min_clearance": 30.0,
            "min_threat_margin": 5.0, "waypoints": [[0.0, 0.0, 50.0], [900.0, 900.0, 60.0]], "history": [1.0],
            "history_nfev": [30], "passed": True,
            "wind_sample": 0, "flight_seed": 123}
    rec = record_from_dict(line, "paths")
    assert isinstance(rec, RunRecord) and rec.wind_sample == 0 and rec.gust_seed is None


def test_a_seed_sequence_written_as_json_is_the_same_sequence_read_back():
    ss = wind_seeds(7, "paper-case1", "schho", 3, 1).gusts
    doc = json.loads(json.dumps(seed_doc(ss)))
    again = np.random.SeedSequence(doc["entropy"], spawn_key=tuple(doc["spawn_key"]))
    assert np.array_equal(np.random.default_rng(again).random(8), np.random.default_rng(ss).random(8))


def test_a_format_2_path_record_reads_its_list_seeds_as_format_3_writes_them():
    line = {"format": 2, "key": ["c", "pso", 0, "paper", 0], "scenario": "c", "algorithm": "pso", "run": 0,
            "protocol": "paper", "seed": 5, "pop_size": 30, "iterations": 200, "max_nfev": None, "cost": 0.6,
            "feasible": True, "n_violations": 0, "violation": None, "nfev": 100, "nit": 10, "time": 0.1,
            "peak_mem_bytes": None, "length": 1300.0, "avg_height": 60.0, "terms": [1, 0.3, 0.1],
            "min_clearance": 30.0, "min_threat_margin": 5.0, "waypoints": [[0.0, 0.0, 50.0], [900.0, 900.0, 60.0]],
            "history": [1.0], "history_nfev": [30],
            "passed": True, "wind_sample": 0, "wind_seed": [123, [4, 0]], "gust_seed": [123, [4, 1]]}
    rec = record_from_dict(line, "paths")
    assert rec.wind_seed == {"entropy": 123, "spawn_key": [4, 0]} and rec.gust_seed == {"entropy": 123, "spawn_key": [4, 1]}
    assert record_from_dict(json.loads(json.dumps(rec.to_dict())), "paths") == rec
    from flightcheck.batch import comparable

    as_written = {**rec.to_dict(), "format": 2, "wind_seed": [123, [4, 0]], "gust_seed": [123, [4, 1]]}
    assert comparable(as_written) == comparable(rec)  # a format 2 line compares equal to its record read back
    with pytest.raises(InputError, match=r"field 'wind_seed' must be dict \| None, got 'garbage'"):
        record_from_dict({**rec.to_dict(), "wind_seed": "garbage"}, "paths")
