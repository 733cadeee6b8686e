"""Score a policy against the impedance baseline and against its own base (a zero residual,
`rl-base`) on library plans (the training distribution, not the evaluation cases): ratios of mean
tracking errors per body, < 1 is better; mean and worst over the plans; and the number of
(plan, body) cells in which the policy is worse than impedance, which is how the goal
("below both baselines for every body") reads on the library.

    spacecrawl validate POLICY [POLICY ...] [--library DIR] [--plans N] [--out FILE]

Prints one JSON line per policy (and writes them to --out). Used to pick a run's checkpoint
(exported with `spacecrawl train --export-only --checkpoint ...`) on a held-out library
(`python -m spacecrawl.learn.plan_library out/library_val --seed 1 --plans 16`), never on the training
plans nor on the evaluation cases.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.executor import run_tasks
from spacecrawl.paths import write_atomic
from spacecrawl.plan.track import load_track_plan


def validate(policy: str | Path, library: str | Path, n_plans: int = 8) -> dict:
    """One policy's scores on the first n_plans plans of a library."""
    return validate_many([policy], library, n_plans)[0]


def validate_many(policies: list[str | Path], library: str | Path, n_plans: int = 8,
                  on_result=None, cache: str | Path | None = None, jobs: int = 1,
                  cluster: str | None = None) -> list[dict]:
    """Several policies (e.g. one run's checkpoints) on the same plans: impedance is tracked once
    per plan, and each distinct base (policy.json "base") once per plan. on_result(dict) sees
    each policy's scores as they come. cache: a JSON file that keeps the baselines' errors between
    calls (keyed by plan and base; delete it when the simulator or the controllers change).
    jobs > 1 runs that many tracking runs at once, each in its own process; `cluster` runs them on
    a Ray cluster (spacecrawl/executor.py). Workers only return errors: the cache is written here."""
    from spacecrawl.learn.controller import resolve_policy

    dirs = sorted(Path(library).glob("plan_*"))[:n_plans]
    if not dirs:
        raise SpacecrawlError(f"no library plans in {library}")
    for policy in policies:  # every policy is readable before any work starts
        resolve_policy(policy)
    for d in dirs:  # and every plan
        load_track_plan(d)
    store = json.loads(Path(cache).read_text()) if cache and Path(cache).is_file() else {}
    base_key = {str(p): _base_key(json.loads(resolve_policy(p)[1].read_text())) for p in policies}

    # the baselines not in the store yet (each distinct one once), then every policy's runs:
    # (store key or None, plan dir, what tracks it, policy)
    baselines = {f"{d.resolve()}|impedance": (d, "impedance", None) for d in dirs}
    for p in policies:
        for d in dirs:
            baselines.setdefault(f"{d.resolve()}|base {base_key[str(p)]}", (d, "rl-base", str(p)))
    todo = [(key, *run) for key, run in baselines.items() if key not in store]
    todo += [(None, d, "rl", str(p)) for p in policies for d in dirs]
    results: dict[tuple[Path, str], dict] = {}  # (plan dir, policy) -> the policy's errors there
    out: list[dict] = []

    def score(policy: str) -> None:
        imp = [store[f"{d.resolve()}|impedance"] for d in dirs]
        bases = [store[f"{d.resolve()}|base {base_key[policy]}"] for d in dirs]
        over_imp, over_base, above = [], [], []
        for plan_dir, i, b in zip(dirs, imp, bases):
            rl = results[(plan_dir, policy)]
            over_imp.append({k: rl[k] / i[k] for k in rl})
            over_base.append({k: rl[k] / b[k] for k in rl})
            # which cells, so that a failing one can be tracked again and looked at
            above += [{"plan": plan_dir.name, "body": k, "rl_over_impedance": round(rl[k] / i[k], 3)}
                      for k in rl if rl[k] > i[k]]
        res = {"policy": policy, "plans": len(dirs), "cells_above_impedance": len(above),
               "above_impedance": above,
               "cells": len(dirs) * len(over_imp[0]),
               "rl_over_impedance": _stats(over_imp, np.mean), "rl_over_impedance_worst": _stats(over_imp, np.max),
               "rl_over_base": _stats(over_base, np.mean), "rl_over_base_worst": _stats(over_base, np.max),
               "rl_over_base_all": round(float(np.mean([np.mean(list(r.values())) for r in over_base])), 4)}
        meta = json.loads(resolve_policy(policy)[1].read_text())
        res["samples"], res["iteration"] = meta.get("samples"), meta.get("iteration")
        if on_result is not None:
            on_result(res)
        out.append(res)

    # one batched run per (what tracks, policy) over its plans: all plans in one simulation, or
    # split into `jobs` batches that run in parallel processes
    groups: dict[tuple[str, str | None], list] = {}
    for key, plan_dir, kind, policy in todo:
        groups.setdefault((kind, policy), []).append((key, plan_dir))
    batches = [(kind, policy, chunk) for (kind, policy), runs in groups.items() for chunk in _chunks(runs, jobs)]
    # absolute paths: a cluster worker's working directory is not this one
    tasks = [([d.resolve() for _, d in chunk], kind, policy and str(Path(policy).resolve()))
             for kind, policy, chunk in batches]
    for (kind, policy, chunk), errors in zip(batches, run_tasks(_track, tasks, jobs, cluster=cluster)):
        for (key, plan_dir), err in zip(chunk, errors):  # in order: the baselines, then each policy's plans
            if key is not None:
                store[key] = err
            else:
                results[(plan_dir, policy)] = err
        if cache and chunk[0][0] is not None:
            write_atomic(cache, json.dumps(store))
        if policy is not None and kind == "rl" and all((d, policy) in results for d in dirs):
            score(policy)  # the policy's plans are all tracked: its scores are complete
    return out


def _chunks(runs: list, jobs: int) -> list[list]:
    """`runs` split into at most `jobs` contiguous batches of near-equal size."""
    n = max(1, min(jobs, len(runs)))
    size = -(-len(runs) // n)
    return [runs[i:i + size] for i in range(0, len(runs), size)]


def _base_key(meta: dict) -> str:
    """What decides a policy's base (learn/controller.py `base_controller`): its kind, its options
    and, for the nominal stance, whose dock gate it uses."""
    from spacecrawl.control.lead import LeadOptions

    base = dataclasses.asdict(LeadOptions.from_json(meta["base"])) if "base" in meta else None
    key = {"base": base, "kind": meta.get("base_controller", "impedance")}
    if key["kind"] == "nominal":
        key["gate"] = meta.get("nominal_gate", "default")
    return json.dumps(key, sort_keys=True)


def _track(plan_dirs: list[Path], kind: str, policy: str | None) -> list[dict]:
    """The mean errors of every plan tracked in one batch: by impedance, a policy's base (rl-base)
    or the policy (rl)."""
    from spacecrawl.evaluate import runner
    from spacecrawl.evaluate.controllers import make_controller

    plans = [load_track_plan(d) for d in plan_dirs]
    results = runner.run_tracking_batch(plans, make_controller(kind, policy=policy))
    return [r.summary["mean_error_m"] for r in results]


def _stats(ratios: list[dict], how) -> dict:
    return {k: round(float(how([r[k] for r in ratios])), 3) for k in ratios[0]}
