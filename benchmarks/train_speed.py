"""Training speed: env steps per second of residual and pure-PPO training, in the same run.

    python -m benchmarks.train_speed                       # prior = the SCvx expert
    python -m benchmarks.train_speed --prior unguided --n-envs 2 --n-steps 512 --timesteps 4096 --repeats 3
    python -m benchmarks.train_speed --prior-kwarg replan_interval=null   # the expert planning once per episode
    python -m benchmarks.train_speed --prior expert-identify --truth structural --dispersions titan --n-envs 4

(from the repository root; ``python benchmarks/train_speed.py`` works too once the package is
installed, ``pip install -e .``).

Both agents train with the same n_envs, n_steps, batch size and epochs (the residual entry of
hyperparams/ppo.yml with n_steps/batch_size overridden; the PPO entry likewise), on the same
training envs (start="random", wind="titan", and the given ``--truth`` and ``--dispersions``: the
mismatch study's "both" world is ``--truth structural --dispersions titan``). Each measurement is one
``learn(timesteps)`` call (rollouts and PPO updates), after an untimed warm-up call that loads the
numba kernels in every worker; repeats alternate ppo / residual so both see the same machine load. Prints the median
env-steps/s of each, the ratio residual / ppo (goal >= 0.25) and the residual's rate against
the training-throughput goal of 1,000 env-steps/s on the machine it runs on. The residual's rate is
bounded by its prior's: ``python -m benchmarks.expert_profile`` splits the prior's time per step
into the solver's and the rest.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

from agents.training import (
    AGENTS,
    TrainConfig,
    build_model,
    make_train_env,
    parse_assignments,
    resolve_hyperparams,
    set_torch_threads,
)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--prior", default="expert", help="residual's prior, a registered policy (default: expert)")
    p.add_argument(
        "--prior-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keyword for the prior's factory, e.g. replan_interval=null (repeatable)",
    )
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--n-steps", type=int, default=512, help="rollout steps per env")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--timesteps", type=int, default=4096, help="env steps per measurement")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--wind", default="titan")
    p.add_argument("--truth", default="rigid", help="truth model preset of the training envs (default: rigid)")
    p.add_argument("--dispersions", default="none", help="model dispersions of the training envs (default: none)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads of the learner (0: torch's default)")
    a = p.parse_args(argv)
    prior = a.prior
    hp_over = {"n_steps": a.n_steps, "batch_size": a.batch_size}
    runs = {}
    for agent in AGENTS:
        cfg = TrainConfig(
            agent=agent,
            n_envs=a.n_envs,
            timesteps=a.timesteps,
            wind=a.wind,
            truth=a.truth,
            dispersions=a.dispersions,
            prior=prior,
            prior_kwargs=parse_assignments(a.prior_kwarg, "--prior-kwarg") if agent == "residual" else {},
            hyperparams=hp_over,
            eval_freq=0,
            checkpoint_freq=0,
            progress_bar=False,
            tensorboard=False,
            torch_threads=a.torch_threads or None,
            # both agents on the raw task and the same kind of vector env: PPO's training options
            # (0.5 s decisions, features, shaping) and its native vector env would change what a step is
            **(
                {"decision_interval": 1, "features": False, "shaping_weight": 0.0,
                 "vec_env": "subproc" if a.n_envs > 1 else "dummy"}
                if agent == "ppo" else {}
            ),
        )  # fmt: skip
        hp = resolve_hyperparams(cfg)
        set_torch_threads(cfg.torch_threads)
        env = make_train_env(cfg, hp)
        model = build_model(cfg, hp, env)
        model.learn(a.n_steps * a.n_envs)  # warm-up: numba kernels, torch
        runs[agent] = (model, env, [])
    try:
        for _ in range(a.repeats):
            for model, _, rates in runs.values():
                t0 = time.perf_counter()
                model.learn(a.timesteps, reset_num_timesteps=False)
                rates.append(a.timesteps / (time.perf_counter() - t0))
    finally:
        for _, env, _ in runs.values():
            env.close()
    med = {agent: statistics.median(r[2]) for agent, r in runs.items()}
    print(
        f"prior={prior} prior_kwargs={a.prior_kwarg} n_envs={a.n_envs} n_steps={a.n_steps} batch_size={a.batch_size} "
        f"timesteps={a.timesteps} repeats={a.repeats} torch_threads={a.torch_threads or 'default'} "
        f"truth={a.truth} dispersions={a.dispersions} cores={os.cpu_count()}"
    )
    for agent, (_, _, rates) in runs.items():
        print(f"{agent:9s} median {med[agent]:8.1f} env-steps/s   (runs: {', '.join(f'{r:.1f}' for r in rates)})")
    ratio = med["residual"] / med["ppo"]
    print(f"ratio residual/ppo = {ratio:.3f}   (goal >= 0.25: {'met' if ratio >= 0.25 else 'NOT met'})")
    goal = med["residual"] >= 1000.0
    print(f"residual {med['residual']:.1f} env-steps/s   (goal >= 1000 env-steps/s: {'met' if goal else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
