"""Train the PPO or the residual agent on TitanParafoil-v0 (see docs/agents.md).

    python train.py --agent residual --timesteps 500000 --seed 0 --n-envs 8 --wind titan --out runs/
    python train.py --agent residual --prior unguided --timesteps 2048 --n-envs 2   # a quick smoke run
    python train.py --agent ppo --timesteps 600000 --seed 0          # PPO from scratch (native vector env)
    python train.py --agent ppo --decision-interval 5 --features --shaping-gamma 0.99 --shaping-weight 1
    python train.py --agent ppo --resume runs/ppo_s0_20250101-120000 --timesteps 3000000

Hyperparameters come from hyperparams/ppo.yml (rl-zoo3 format; entry TitanParafoil-v0 for ppo,
TitanParafoilResidual-v0 for residual); flags override it. Prints the run directory, then the
command that evaluates the agent it saved. Ctrl-C or SIGTERM saves the model at the current step
and prints the command that resumes (a second one stops at once, saving the same way). A resume
refuses settings that would change what the model is (agent, training options, world, network,
normalisation) and applies the learning settings given (see agents/training/resume.py).
"""

from __future__ import annotations

import argparse
import logging
import shlex
import signal
import sys

from agents.files import describe_os_error
from agents.training import (
    AGENTS,
    HYPERPARAMS_FILE,
    STARTS,
    VEC_ENVS,
    WINDS,
    TrainConfig,
    TrainingInterrupted,
    evaluate_command,
    parse_assignments,
    train,
)
from titan_physics.dispersions import DISPERSION_PRESETS
from titan_physics.truth import TRUTH_PRESETS
from titan_physics.warmup import ensure_compiled


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", choices=AGENTS, default="residual", help="residual (on --prior) or ppo (from scratch)")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the YAML's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="training envs are seeded seed + i; torch and SB3 with seed")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the YAML's n_envs)")
    p.add_argument("--wind", choices=WINDS, default="titan", help="wind of the training and evaluation envs")
    p.add_argument("--start", choices=STARTS, default="random", help="training start distribution")
    p.add_argument(
        "--dispersions",
        choices=list(DISPERSION_PRESETS),
        default="none",
        help="model dispersions of the training and evaluation envs (domain randomisation; default: none)",
    )
    p.add_argument(
        "--truth",
        choices=list(TRUTH_PRESETS),
        default="rigid",
        help="truth model of the training and evaluation envs (structural: a vehicle that is not the prior's "
        "design model; default: rigid, the design model)",
    )
    p.add_argument("--out", default="runs", help="parent directory of the run directory")
    p.add_argument(
        "--prior",
        default="expert",
        help="residual's prior, a registered policy name (default: the SCvx expert; "
        "--prior-kwarg replan_interval=null makes it plan once per episode)",
    )
    p.add_argument(
        "--prior-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keyword for the prior's factory, e.g. replan_interval=null (repeatable)",
    )
    p.add_argument(
        "--design-envs",
        type=int,
        default=0,
        metavar="K",
        help="with --truth: the first K training envs fly the design model instead (default: 0)",
    )
    p.add_argument(
        "--prior-features",
        action="store_true",
        help="residual: also observe the prior's guidance state (tracking error, time to go, aim point, wind estimate)",
    )
    p.add_argument(
        "--residual-scale", type=float, default=None, help="residual's scale in (0, 2] (default: the YAML's, else 0.5)"
    )
    p.add_argument(
        "--hyperparams-file", default=str(HYPERPARAMS_FILE), help="rl-zoo3-format YAML (default: hyperparams/ppo.yml)"
    )
    p.add_argument(
        "--hyperparams",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters of the YAML entry, e.g. learning_rate=1e-4 n_steps=512",
    )
    p.add_argument(
        "--env-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="TitanParafoil-v0 option, e.g. max_time=100 (repeatable)",
    )
    p.add_argument(
        "--critic-warmup-steps",
        type=int,
        default=0,
        help="zero-residual env steps to fit the critic on before training (residual; 0: off)",
    )
    p.add_argument("--critic-warmup-epochs", type=int, default=10, help="fitting epochs of the critic warm-up")
    p.add_argument(
        "--decision-interval",
        type=int,
        default=None,
        metavar="K",
        help="ppo: act every K control steps (default: the YAML entry's env_wrapper, else 1)",
    )
    p.add_argument(
        "--features",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="ppo: observe the target-relative features instead of the raw observation (default: the YAML's)",
    )
    p.add_argument(
        "--shaping-gamma",
        type=float,
        default=None,
        metavar="G",
        help="ppo: potential-based shaping with discount G, the agent's gamma (default: the YAML's, else off)",
    )
    p.add_argument(
        "--shaping-weight",
        type=float,
        default=None,
        metavar="W",
        help="ppo: shaping weight [1/m] on the horizontal distance (0: shaping off; default: the YAML's, else 1)",
    )
    p.add_argument("--eval-freq", type=int, default=50_000, help="env steps between evaluations (0: off)")
    p.add_argument("--eval-episodes", type=int, default=13, help="episodes per evaluation (13 paper cells)")
    p.add_argument("--checkpoint-freq", type=int, default=100_000, help="env steps between checkpoints (0: off)")
    p.add_argument("--resume", default=None, help="checkpoint zip or run directory to continue from")
    p.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default="auto",
        help="training envs: auto (ppo: native; residual: subproc for n-envs > 1, else dummy), subproc, dummy, "
        "ray (each env a Ray actor, "
        "on a running Ray instance or a local one), native (ppo only: the batched titan_env.vector env, "
        "where installed)",
    )
    p.add_argument("--device", default="cpu", help="torch device of the learner (default: cpu)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads of the learner (0: torch's default)")
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar on the console")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard events in <run>/logs")
    p.add_argument("-v", "--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    return p


def parse_args(argv=None) -> TrainConfig:
    """The TrainConfig of the command line ``argv`` (``ValueError`` for a bad value)."""
    a = build_parser().parse_args(argv)
    return TrainConfig(
        agent=a.agent,
        timesteps=a.timesteps,
        seed=a.seed,
        n_envs=a.n_envs,
        wind=a.wind,
        start=a.start,
        dispersions=a.dispersions,
        truth=a.truth,
        design_envs=a.design_envs,
        out=a.out,
        prior=a.prior,
        prior_kwargs=parse_assignments(a.prior_kwarg, "--prior-kwarg"),
        residual_scale=a.residual_scale,
        prior_features=a.prior_features,
        hyperparams_file=a.hyperparams_file,
        hyperparams=parse_assignments(a.hyperparams, "--hyperparams"),
        env_kwargs=parse_assignments(a.env_kwarg, "--env-kwarg"),
        critic_warmup_steps=a.critic_warmup_steps,
        critic_warmup_epochs=a.critic_warmup_epochs,
        decision_interval=a.decision_interval,
        features=a.features,
        shaping_gamma=a.shaping_gamma,
        shaping_weight=a.shaping_weight,
        eval_freq=a.eval_freq,
        eval_episodes=a.eval_episodes,
        checkpoint_freq=a.checkpoint_freq,
        resume=a.resume,
        vec_env=a.vec_env,
        device=a.device,
        torch_threads=a.torch_threads or None,
        progress_bar=not a.no_progress_bar,
        tensorboard=not a.no_tensorboard,
        verbose=a.verbose,
    )


def resume_command(argv, run_dir) -> str:
    """The command line ``argv`` (train.py's arguments) with ``--resume run_dir`` in place of any
    ``--resume`` it had."""
    args, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--resume":
            skip = True
        elif not a.startswith("--resume="):
            args.append(a)
    return " ".join(shlex.quote(a) for a in ["python", "train.py", *args, "--resume", str(run_dir)])


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("guidance").setLevel(logging.WARNING)  # one line per SCvx plan is noise here
    argv = list(sys.argv[1:] if argv is None else argv)
    # Ctrl-C raises KeyboardInterrupt (train() takes it over while it learns), even when this process
    # was started with SIGINT ignored (a background job of a non-interactive shell)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        config = parse_args(argv)
        # the numba kernels load (or compile, announced) before training's progress output
        ensure_compiled(announce=lambda message: print(message, file=sys.stderr, flush=True))
        run_dir = train(config)
    except TrainingInterrupted as e:
        print(e.run_dir)
        print(f"interrupted: {e}; resume with: {resume_command(argv, e.run_dir)}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("interrupted before training started: nothing was saved", file=sys.stderr)
        return 130
    except OSError as e:  # a file-system error: one line naming the path and what was wrong
        print(f"error: {describe_os_error(e) if e.filename else e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(run_dir)
    print(f"evaluate it with: {evaluate_command(run_dir, config)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
