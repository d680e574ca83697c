"""The shipped SA-CADRL weights on the paper's symmetric canonical cases.

The paper: on perfectly symmetric cases "the left and right-handed SA-CADRL policies
always select the correct passing side according to the respective norm".
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import agents
from agents.rollout import simulate
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.metrics import passing_side
from crowdnav_gym.scenarios import Case

CONFIG = CrowdNavConfig(num_agents=4, num_slots=3)
#: The SA-CADRL(none) weights shipped until the retraining of 82f1fb4 (600 + 20 episodes,
#: trained with the literal proximity penalty), with which the mechanism cases below were
#: found. The retrained network no longer shows those problems in these cases, so the
#: tests that contrast a mechanism on and off keep the network that needed it.
EARLIER_NONE = Path(__file__).parent / "data" / "sa-cadrl-none-earlier.pt"
# (case, side on which agent 0 keeps agent 1 under the right-handed norm)
CASES = [
    (scenarios.passing(), "right"),
    (scenarios.passing(radius=(0.3, 0.5), v_pref=(1.0, 0.6)), "right"),
    (scenarios.passing(offset=0.2), "right"),
    (scenarios.passing(offset=-0.2), "right"),
    (scenarios.overtaking(), "left"),  # overtake on the left: the slower one on the right
]
MIRROR = {"right": "left", "left": "right"}


@pytest.mark.parametrize("norm", ["right", "left"])
@pytest.mark.parametrize(("case", "right_handed_side"), CASES)
def test_sa_cadrl_picks_the_norms_side_on_symmetric_cases(norm, case, right_handed_side):
    policy = agents.load_policy(f"sa-cadrl-{norm}", CONFIG)
    traj = simulate(case, policy, CONFIG, np.random.default_rng(0)).trajectory
    assert traj.reached.all() and not traj.collided.any()
    expected = right_handed_side if norm == "right" else MIRROR[right_handed_side]
    assert passing_side(traj) == expected


@pytest.mark.parametrize("name", agents.POLICY_NAMES[1:])
def test_every_shipped_policy_loads_with_its_record(name):
    import json

    path = agents.weights_path(name)
    record = json.loads(path.with_suffix(".json").read_text())
    for key in ("command", "seed", "commit", "training_curve", "final_validation_metrics"):
        assert key in record
    # The policy's lookahead scores with the reward the record names.
    lookahead = {**record["reward"], **record.get("lookahead_reward", {})}
    assert agents.load_policy(name, CONFIG).config.reward() == lookahead
    assert record["episodes"] >= 100 and len(record["training_curve"]) >= 4
    policy = agents.load_policy(name, CONFIG)
    tr = simulate(scenarios.passing(offset=0.3), policy, CONFIG).trajectory
    assert tr.reached.all() and not tr.collided.any()


def _least_gap(traj, case) -> float:
    rel = traj.position[:, 1] - traj.position[:, 0]
    both = traj.active[:, 0] & traj.active[:, 1]
    gaps = np.hypot(rel[:, 0], rel[:, 1]) - case.radius[0] - case.radius[1]
    return float(gaps[both].min())


def test_the_lookahead_margin_widens_the_canonical_crossing():
    case = scenarios.crossing()
    from agents.value_policy import LOOKAHEAD_COMFORT_DISTANCE, SACADRLPolicy

    shipped = agents.load_policy("sa-cadrl-none", CONFIG)
    assert shipped.config.comfort_distance == LOOKAHEAD_COMFORT_DISTANCE
    paper = SACADRLPolicy(shipped.net, shipped.config.replace(comfort_distance=0.2))
    gaps = []
    for policy in (paper, shipped):
        traj = simulate(case, policy, CONFIG, np.random.default_rng(0)).trajectory
        assert traj.reached.all() and not traj.collided.any()
        gaps.append(_least_gap(traj, case))
    # Planned at 0.2 m the pass ends just above it; the margin keeps about 0.3 m.
    assert gaps[1] >= 0.28 and gaps[1] > gaps[0] + 0.05


@pytest.mark.parametrize("name", agents.POLICY_NAMES[1:])
@pytest.mark.parametrize("v_pref", [0.34, 1.0])
def test_a_lone_agent_runs_straight_to_its_goal(name, v_pref):
    # The network's values of neighbouring headings differ by less than its error for a
    # slow agent; the free run's own value (and the cap at it) makes the straight run
    # the best, and the arrival timed at the goal tolerance keeps it straight to the end.

    config = CrowdNavConfig(num_agents=1, num_slots=3)
    goal = 7.63 * np.array([[np.cos(1.0), np.sin(1.0)]])
    case = Case(np.zeros((1, 2)), goal, np.array([0.3]), np.array([v_pref]))
    straight = 7.63 / v_pref
    policy = agents.load_policy(name, config)
    traj = simulate(case, policy, config).trajectory
    assert traj.reached.all() and abs(traj.time_to_goal[0] - straight) <= 1e-6
    if v_pref > 0.5:
        return
    if name == "sa-cadrl-none":
        policy = agents.load_policy(name, config, weights=EARLIER_NONE)
    # Without free runs and the cap, and with the fixed 2 s horizon of every agent (with the
    # lookahead distance, a slow agent looks 4 s ahead, where the network's noise matters
    # less), the network's noise on a lone agent's values shows.
    for attr in ("lookahead", "pair_lookahead"):
        if hasattr(policy, attr):
            la = getattr(policy, attr)
            bare = replace(
                la, horizon=2.0, horizon_distance=None, free_run_clearance=None, bound_values=False
            )
            setattr(policy, attr, bare)
    assert simulate(case, policy, config).trajectory.time_to_goal[0] - straight > 0.15


def test_an_agent_with_nobody_in_its_way_does_not_wait():
    # A 2-agent crossing where the network valued standing still above walking on, and
    # both above what any state can be worth; capped at that bound, walking on wins.

    config = CrowdNavConfig(num_agents=2, num_slots=3)
    case = Case(
        np.array([[1.18, 2.56], [4.78, -2.6]]),
        np.array([[3.21, -2.38], [-2.4, 4.55]]),
        np.array([0.48, 0.48]),
        np.array([0.98, 0.81]),
    )
    straight = np.hypot(*(case.goal - case.start).T) / case.v_pref
    stood, extra = [], []
    for bound in (True, False):
        policy = agents.load_policy("sa-cadrl-none", config, weights=EARLIER_NONE)
        # The case was found with a fixed 2 s horizon for every agent (with the lookahead
        # distance the waiting agent looks 2.5 s ahead and walks on, capped or not).
        policy.lookahead = replace(
            policy.lookahead, horizon=2.0, horizon_distance=None, bound_values=bound
        )
        traj = simulate(case, policy, config).trajectory
        speed = np.hypot(*np.diff(traj.position[:, 1], axis=0).T) / config.dt
        stood.append(config.dt * int((speed[:60] < 0.1 * case.v_pref[1]).sum()))
        extra.append(traj.time_to_goal[1] - straight[1])
    assert stood[0] == 0.0 and extra[0] < 0.3
    assert stood[1] > 3.0 and extra[1] > 3.0
    # The shipped policy, as loaded, walks on too.
    traj = simulate(case, agents.load_policy("sa-cadrl-none", config), config).trajectory
    speed = np.hypot(*np.diff(traj.position[:, 1], axis=0).T) / config.dt
    assert (speed[:60] < 0.1 * case.v_pref[1]).sum() == 0
    assert traj.time_to_goal[1] - straight[1] < 0.3


@pytest.mark.parametrize("name", agents.POLICY_NAMES[1:])
def test_agents_arriving_beside_others_paths_keep_their_distance(name):
    # A 4-agent case (from the 4-agent gate set) where goals lie beside the others'
    # paths. While the lookahead let an arriving step's +1 waive the proximity penalty
    # of the pass on its way in, every learned policy cut within 0.02-0.09 m of
    # someone here; charged as the env's steps would be, they keep 0.2-0.3 m.
    from crowdnav_gym.metrics import min_separation

    config = CrowdNavConfig(num_agents=4, num_slots=3)
    case = Case(
        np.array([[-0.13, -1.81], [4.04, -2.89], [3.59, -1.43], [-1.9, 0.51]]),
        np.array([[4.58, -2.38], [0.22, -0.57], [-1.47, 2.03], [3.86, 0.73]]),
        np.array([0.39, 0.28, 0.45, 0.32]),
        np.array([1.54, 0.32, 1.19, 0.82]),
    )
    traj = simulate(case, agents.load_policy(name, config), config).trajectory
    assert traj.reached.all()
    assert min_separation(traj) >= 0.15


def test_a_fast_agent_passes_a_slow_one_at_speed_with_its_own_lookahead_distance():
    # A head-on swap of the 2-agent gate set, 1.55 against 0.3 m/s: with a fixed 2 s
    # horizon the fast agent plans 3.1 m straight runs, none of which clears the slow
    # one, and creeps round it at 0.4 v_pref; looking 2 m ahead (1.5 s, the floor), it
    # goes round.
    config = CrowdNavConfig(num_agents=2, num_slots=3)
    case = scenarios.test_set(400, 2, 4039, config, interacting=True, symmetric_fraction=0.3)[351]
    assert case.name == "random-swap" and np.allclose(case.v_pref, [1.55, 0.3], atol=0.01)
    straight = np.hypot(*(case.goal - case.start).T) / case.v_pref
    extra = {}
    for label, distance in (("own", 2.0), ("fixed", None)):
        policy = agents.load_policy("sa-cadrl-none", config, weights=EARLIER_NONE)
        horizon = 4.0 if distance else 2.0
        policy.lookahead = replace(policy.lookahead, horizon=horizon, horizon_distance=distance)
        traj = simulate(case, policy, config, np.random.default_rng(351)).trajectory
        assert traj.reached.all()
        extra[label] = traj.time_to_goal - straight
    assert extra["own"][0] < 1.0 < 1.4 < extra["fixed"][0]
    assert extra["own"].mean() < extra["fixed"].mean() - 0.3
