"""Random search on Fig. 5.1's topology near Table 5.1: a network that keeps all three Ch. 4 rules
and still rotates the object in the fingertip simulator?

Every network has ``sim.matsuoka.CHAPTER5_STRUCTURE``'s seven connections, each with its own
weight (1.2–3.6, Table 5.1: 2.3), τ 0.6–1.3 (0.9), τ′ 6–18 (12.0), β 2–4.5 (3.0), u0 7.0 (the
output's scale only).  Stage one integrates all of them (RK4, ``integrate_batch``) from two
starts and scores the steady pattern with the project's ``pipeline.cycles.check_rules`` (the
contact stage's rules and tolerance from params.yaml); stage two runs the best
``--physics`` networks in the fingertip simulator (``sim.fingertip_rotation.simulate_rotation``, the
stage's defaults, Eq. 5.4 feedback off, 30 s) and reports whether they rotate the object
(|rotation per cycle| > 0.05 rad without a drop).

    nice -n 5 .venv/bin/python research/chapter5_rules_search.py --seed 1 --networks 20000 --out ch5.jsonl

Result (2026-12-17, seed 1, 20001 networks with Table 5.1 first): Table 5.1 on the
reconstruction breaks ring>index (lag −0.113; thumb>ring −0.015, index>thumb −0.005) and
rotates 1.91 rad per cycle; 14761 networks were steady from both starts and 1074 kept all
three rules within 0.05.  The nearest to Table 5.1 (every parameter within 22 %: τ 1.10,
τ′ 9.87, β 2.90, weights 1.94–2.54; worst lag 0.049, period 4.49 s) rotates the object
1.86 rad per cycle without a drop; five of the six nearest rotate (1.65–1.86 rad per cycle),
one drops it.  So such a network exists; the stages keep the thesis' constants.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from pipeline.cycles import check_rules
from pipeline.params import read_params_file
from sim.fingertip import Params as FingertipParams
from sim.fingertip_rotation import CpgDriver, rotation_metrics, simulate_rotation
from sim.matsuoka import CHAPTER5_STRUCTURE, FINGERS, MatsuokaNetwork, NetworkBatch, integrate_batch

RANGES = {"tau": (0.6, 1.3), "tau_prime": (6.0, 18.0), "beta": (2.0, 4.5), "weight": (1.2, 3.6)}
STARTS = (np.array([0.5, 0.375, 0.25, 0.125]), np.array([0.1, 0.9, 0.4, 0.6]))


def sample(rng: np.random.Generator, n: int) -> list[MatsuokaNetwork]:
    log_uniform = lambda key, size=None: np.exp(rng.uniform(*np.log(RANGES[key]), size))  # noqa: E731
    networks = []
    for _ in range(n):
        weights = CHAPTER5_STRUCTURE * log_uniform("weight", CHAPTER5_STRUCTURE.shape)
        networks.append(MatsuokaNetwork(log_uniform("tau"), log_uniform("tau_prime"), log_uniform("beta"), 7.0,
                                        weights, FINGERS))
    return networks


def rule_scores(networks, rules, tolerance) -> list[dict]:
    """Per network: the worst rule lag over both starts (inf where not steady or patterns differ)."""
    batch = NetworkBatch.of(networks)
    tau = batch.tau[:, None]
    results = [integrate_batch(batch, 250 * float(batch.tau.max()), float(batch.tau.min()) / 10,
                               initial_u=start[None, :] * 7.0 * np.ones_like(tau)) for start in STARTS]
    out = []
    for i, network in enumerate(networks):
        worst, lags = np.inf, None
        if all(r.steady[i] and r.patterns[i] is not None for r in results):
            rows = [check_rules(r.patterns[i], rules, tolerance) for r in results]
            if all(row["release_lag_phase"] is not None for rs in rows for row in rs):
                lags = {row["rule"]: row["release_lag_phase"] for row in rows[0]}
                worst = max(abs(row["release_lag_phase"]) for rs in rows for row in rs)
        out.append({"network": network.to_json(), "worst_rule_lag": worst, "lags": lags,
                    "period_s": float(results[0].period_s[i])})
    return out


def distance(network_json: dict, reference: MatsuokaNetwork) -> float:
    """Largest |log(value / Table 5.1 value)| over τ, τ′, β and the seven weights."""
    present = CHAPTER5_STRUCTURE > 0
    ratios = [network_json["tau"] / reference.tau, network_json["tau_prime"] / reference.tau_prime,
              network_json["beta"] / reference.beta,
              *(np.asarray(network_json["weights"])[present] / reference.weights[present])]
    return float(np.abs(np.log(ratios)).max())


def rotates(network_json: dict, duration_s: float = 30.0) -> dict:
    params = FingertipParams()
    episode = simulate_rotation(CpgDriver(MatsuokaNetwork.from_json(network_json), dt=params.control_dt_s),
                                duration_s, params.model_spec(), params.gains(), params.control_dt_s, params.settle_s)
    metrics = rotation_metrics(episode, params.drop_distance_m)
    return {k: metrics[k] for k in ("rotation_rad_per_cycle", "dropped")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--networks", type=int, default=20000)
    parser.add_argument("--physics", type=int, default=6)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    contact = read_params_file("params.yaml")["contact"]
    rules, tolerance = list(contact["rules"]), float(contact["rule_tolerance"])
    rng = np.random.default_rng(args.seed)
    table51 = MatsuokaNetwork(0.9, 12.0, 3.0, 7.0, 2.3 * CHAPTER5_STRUCTURE, FINGERS)
    scored = []
    for chunk in range(0, args.networks, 2000):
        networks = ([table51] if chunk == 0 else []) + sample(rng, min(2000, args.networks - chunk))
        scored += rule_scores(networks, rules, tolerance)
    for row in scored:
        row["distance_from_table_5_1"] = distance(row["network"], table51)
    order = sorted(range(len(scored)), key=lambda i: scored[i]["worst_rule_lag"])
    passing = sorted((i for i in order if scored[i]["worst_rule_lag"] <= tolerance),
                     key=lambda i: scored[i]["distance_from_table_5_1"])
    for i in [0] + passing[:args.physics]:
        if np.isfinite(scored[i]["worst_rule_lag"]):
            scored[i]["physics"] = rotates(scored[i]["network"])
    with open(args.out, "w") as out:
        for row in scored:
            out.write(json.dumps(row, default=float) + "\n")
    steady = sum(np.isfinite(r["worst_rule_lag"]) for r in scored)
    print(f"{len(scored)} networks (Table 5.1 first: worst lag {scored[0]['worst_rule_lag']:.3f}, "
          f"lags {scored[0]['lags']}, physics {scored[0].get('physics')}); {steady} steady from both starts; "
          f"{len(passing)} keep all three rules within {tolerance}; the nearest to Table 5.1 (max |log ratio| of "
          f"a parameter) with their fingertip runs:")
    for i in passing[:args.physics]:
        print(json.dumps({k: scored[i][k] for k in ("distance_from_table_5_1", "worst_rule_lag", "lags", "period_s",
                                                      "physics", "network") if k in scored[i]}))


if __name__ == "__main__":
    main()
