"""Campaign seeds against what each run's recorded seed gives (issue 20).

A campaign over a scenario with a lossy [network] and a Gauss-Markov current: every run's scenario must
carry, in both seed fields, what the project's public derivation (``apply_seeds``) makes of the seed the
run records, the parsed scenario must hold them, and the repetitions of one design point must differ.
"""

from __future__ import annotations

import copy

from auvsync_orchestrator.campaign.design import SEED_FIELDS, apply_seeds, make_plan, scenario_data
from auvsync_orchestrator.campaign.spec import parse_spec
from auvsync_orchestrator.campaign.toml_write import dumps
from auvsync_orchestrator.scenario import parse_scenario


def _scenario_file(tmp_path):
    _, data = scenario_data("case1_acoustic")  # TDMA with 20 % Bernoulli loss: its [network] has a seed
    data["experiment"]["stop_time"] = 5.0
    data["environment"] = {"current": {"model": "gauss_markov", "speed": 0.2, "direction": 0.5, "mu": 0.01, "sigma": 0.05,
                                       "speed_max": 0.5, "seed": 99}}
    path = tmp_path / "gm_network.toml"
    path.write_text(dumps(data))
    return path


def _seeds(data):
    return data["network"]["seed"], data["environment"]["current"]["seed"]


def test_every_run_carries_the_seeds_its_recorded_seed_gives(tmp_path):
    path = _scenario_file(tmp_path)
    reps = 3
    plan = make_plan(parse_spec({"campaign": {"scenario": str(path), "repetitions": reps, "seed": 11},
                                 "parameters": {"gains.k1": [0.5, 1.0]}}))
    assert len(plan.runs) == 2 * reps
    assert [t for t, _ in SEED_FIELDS] == ["network", "environment.current"]
    for run in plan.runs:
        # what the run's own recorded seed gives, through the public derivation, on the run's data less its seeds
        want = copy.deepcopy(run.scenario)
        want["network"]["seed"] = want["environment"]["current"]["seed"] = -1
        assert apply_seeds(want, run.seed) == ["network.seed", "environment.current.seed"]
        assert _seeds(run.scenario) == _seeds(want), run.run_id
        # not the scenario file's own values, and the two fields apart
        net_seed, current_seed = _seeds(run.scenario)
        assert net_seed != 1 and current_seed != 99 and net_seed != current_seed
        # and they land in the scenario the run parses
        sc = parse_scenario(run.scenario, "gm_network")
        assert (sc.network.seed, sc.current.seed) == (net_seed, current_seed)
    for point in (0, 1):
        runs = [r for r in plan.runs if r.point == point]
        assert len(runs) == reps and [r.repetition for r in runs] == list(range(reps))
        assert len({r.seed for r in runs}) == reps  # the recorded seeds differ ...
        assert len({_seeds(r.scenario)[0] for r in runs}) == reps  # ... and so do the scenario's, field by field
        assert len({_seeds(r.scenario)[1] for r in runs}) == reps
        assert all(r.parameters == runs[0].parameters for r in runs)
    # another campaign seed gives other runs' seeds
    other = make_plan(parse_spec({"campaign": {"scenario": str(path), "repetitions": reps, "seed": 12},
                                  "parameters": {"gains.k1": [0.5, 1.0]}}))
    assert not {_seeds(r.scenario) for r in plan.runs} & {_seeds(r.scenario) for r in other.runs}


def test_a_seed_the_parameters_set_is_kept(tmp_path):
    path = _scenario_file(tmp_path)
    plan = make_plan(parse_spec({"campaign": {"scenario": str(path), "repetitions": 2, "seed": 3},
                                 "parameters": {"network.seed": [5, 6]}}))
    for run in plan.runs:
        assert run.scenario["network"]["seed"] == run.parameters["network.seed"]
        want = copy.deepcopy(run.scenario)
        apply_seeds(want, run.seed, fixed_paths={"network.seed"})
        assert run.scenario["environment"]["current"]["seed"] == want["environment"]["current"]["seed"]
    currents = [r.scenario["environment"]["current"]["seed"] for r in plan.runs]
    assert len(set(currents)) == len(currents)
