"""The ``sb3-davnav`` command line (also ``python -m sb3_davnav``): parsing only.

Subcommands, each defined the same way (``_add_<name>`` adds its parser, ``_cmd_<name>``
runs it): ``scenes`` (list families and splits, draw a scene), ``bench`` (speed figures,
the learning benchmark), ``soak`` (a leak check), ``train``, ``evaluate``, ``compare`` (an
agent against a kept benchmark run, paired), ``record``,
``quickstart`` (the README's main job) and ``tune`` (an Optuna sweep). Each one turns its
flags into the library's own calls (:mod:`sb3_davnav.training.run`, :mod:`sb3_davnav.evaluation.evaluate`,
:mod:`sb3_davnav.evaluation.videos`, :mod:`sb3_davnav.training.tune`). The flags take their help and
defaults from the config dataclasses' fields (:func:`add_field_option`): every default is
written once, in the library; an option left out passes None on, and the dataclass fills
its own default in.

A user error (bad argument, missing file, wrong model kind: any
:class:`~sb3_davnav.common.errors.DAVNavError`) prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import typing
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from sb3_davnav.common.caching import DEFAULT_CACHE_MB
from sb3_davnav.common.errors import DAVNavError, InputError
from sb3_davnav.common.files import check_writable
from sb3_davnav.common.threads import set_threads, worker_count
from sb3_davnav.common.validation import MAX_SEED, check_int
from sb3_davnav.envs.kinds import SOUNDS, Condition, EnvConfig
from sb3_davnav.evaluation.evaluate import BASELINES, AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.evaluation.specs import agent_specs, model_files_of
from sb3_davnav.evaluation.videos import (
    DEFAULT_EPISODES,
    DEFAULT_FPS,
    OUTCOMES,
    SEARCH_EPISODES,
    default_output,
    record_episodes,
)
from sb3_davnav.formats.model_files import (
    resolve_model_path,
)
from sb3_davnav.training.config import QuickstartConfig, TrainChoice, TrainConfig, train_config, train_config_from_zoo
from sb3_davnav.training.recipes import RECIPES
from sb3_davnav.training.recipes import recipe as get_recipe
from sb3_davnav.training.run import (
    RESUME_OVERRIDES,
    default_log_dir,
    env_processes,
    fresh_log_dir,
    resumed_config,
    run_training,
)
from sb3_davnav.world.sounds import check_fold

__all__ = ["add_field_option", "build_parser", "main"]


# ---------------------------------------------------------------------------- options from fields
def add_field_option(
    parser: argparse.ArgumentParser, owner: type, name: str, *flags: str, default_text: str | None = None, **kwargs: Any
) -> None:
    """Add the option of the dataclass ``owner``'s field ``name``: ``--name-with-dashes``
    (or ``flags``), its help the field's ``metadata["help"]`` followed by the field's default
    (or ``default_text``), its value type that of the default (a False default makes a
    flag). The option's own default is None, so a command passes on only what was given."""
    found = {f.name: f for f in dataclasses.fields(owner)}[name]
    default = found.default if found.default is not dataclasses.MISSING else found.default_factory()  # type: ignore[operator]
    value_type = _value_type(owner, name)
    if value_type is bool:
        kwargs.setdefault("action", "store_true")
    elif value_type in (int, float):
        kwargs.setdefault("type", value_type)
    if default_text is None and default is not None and not isinstance(default, bool):
        default_text = f"{default:,}" if isinstance(default, int) and default >= 10_000 else str(default)
    suffix = f" (default {default_text})" if default_text else ""
    parser.add_argument(
        *(flags or (f"--{name.replace('_', '-')}",)),
        dest=name,
        default=None,
        help=found.metadata["help"] + suffix,
        **kwargs,
    )


def _value_type(owner: type, name: str) -> type | None:
    """The type of a field (``int`` for ``int | None``), or None when it is no plain type."""
    hint = typing.get_type_hints(owner)[name]
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    return args[0] if len(args) == 1 and isinstance(args[0], type) else None


def _given(args: argparse.Namespace, names: Sequence[str]) -> dict[str, Any]:
    """The options among ``names`` that were given on the command line (an option left out
    is None, a flag left out False; a given 0 counts)."""
    found = {name: getattr(args, name, None) for name in names}
    return {name: value for name, value in found.items() if value is not None and value is not False}


# Options whose flag is not the field name with dashes.
_FLAG_NAMES = {"complex_scenarios": "--complex"}


def _flags(names: Iterable[str]) -> str:
    return ", ".join(_FLAG_NAMES.get(name, f"--{name.replace('_', '-')}") for name in names)


# ---------------------------------------------------------------------------- scenes, bench
def _cmd_scenes(args: argparse.Namespace) -> int:
    from sb3_davnav.datasets.embedded import FAMILIES, load_scene

    if args.show is None:
        for name, fam in FAMILIES.items():
            splits = ", ".join(f"{s} {n}" for s, n in fam.splits.items())
            print(
                f"{name:13s} stands in for {fam.stands_in_for}; grid {fam.grid_size} m, "
                f"audio {fam.sample_rate} Hz, {fam.params.min_area:g}-{fam.params.max_area:g} m^2; "
                f"scenes: {splits}"
            )
        return 0
    parts = args.show.split("/")
    if len(parts) != 3 or not (parts[2].isascii() and parts[2].isdigit()):
        raise InputError(f"--show takes FAMILY/SPLIT/INDEX (e.g. replica_like/train/0), got {args.show!r}")
    family, split, index = parts
    out = check_writable(args.output or f"{family}-{split}-{int(index):03d}.png", "--output")
    scene = load_scene(family, split, int(index))
    from sb3_davnav.world.topdown import render_topdown, save_png

    image = render_topdown(scene.plan, nodes_xy=scene.positions)
    try:
        save_png(image, out)
    except OSError as error:
        raise InputError(f"writing {out} failed ({error.strerror or error})") from None
    print(f"{scene!r}: {len(scene.plan.rooms)} rooms, {len(scene.plan.doorways)} doorways, "
          f"{len(scene.plan.furniture)} pieces of furniture -> {out}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    import importlib

    if args.what == "learning":  # hours of training: never part of "all"
        from sb3_davnav.benchmarks import learning

        learning.main(args)
        return 0
    if args.what == "speed":  # minutes of quickstarts: never part of "all" either
        from sb3_davnav.benchmarks import speed

        speed.main(args, quick=args.quick)
        return 0
    names = ["depth", "audio", "env", "train"] if args.what == "all" else [args.what]
    for name in names:
        module = importlib.import_module(f"sb3_davnav.benchmarks.{name}")
        module.main(quick=args.quick)
    return 0


def _cmd_soak(args: argparse.Namespace) -> int:
    from sb3_davnav.benchmarks import soak

    check_int("--steps", args.steps, 1)
    check_int("--report-every", args.report_every, 1)
    check_int("--block", args.block, 1)
    check_int("--seed", args.seed, 0, MAX_SEED)
    check_int("--workers", args.workers, 1)
    if args.cache_mb is not None:
        from sb3_davnav.common.caching import set_cache_budget

        set_cache_budget(args.cache_mb)  # soak.run_workers hands this budget to its workers itself
    soak.main(args.steps, args.report_every, args.block, args.seed, workers=args.workers)
    return 0


# ---------------------------------------------------------------------------- train
_CHOICE_FLAGS = tuple(f.name for f in dataclasses.fields(TrainChoice))
_RUN_FLAGS = ("timesteps", "n_envs", "vec_env", "device", "seed", "eval_freq", "eval_episodes", "save_freq",
              "final_episodes", "workers")
# What --resume cannot change (the run's own settings).
_CLONE_FLAGS = ("clone_decisions", "clone_epochs", "clone_rounds", "clone_learner_horizon")
_RESUME_FIXED = tuple(
    name for name in (*_CHOICE_FLAGS, "config", *_RUN_FLAGS, *_CLONE_FLAGS, "init_policy")
    if name not in RESUME_OVERRIDES
)


def _train_config_from_args(args: argparse.Namespace) -> TrainConfig:
    settings = _given(args, _RUN_FLAGS)
    if args.init_policy is not None:
        oracle = _given(args, _CLONE_FLAGS)
        if oracle:
            raise InputError(f"--init-policy starts from a policy without cloning: {_flags(list(oracle))} "
                             "cannot be combined with it")
        path, note = resolve_model_path(args.init_policy)
        if note:
            print(note, file=sys.stderr)
        settings["init_policy"] = str(path)
    if args.config is not None:
        given = {**_given(args, _CHOICE_FLAGS), **_given(args, _CLONE_FLAGS)}
        given.pop("task", None)  # --task picks the file's entry
        fold = given.pop("sound_fold", None)  # over the file's env_kwargs
        if given:
            raise InputError(f"{_flags(given)} cannot be combined with --config (the config file sets them)")
        cfg = train_config_from_zoo(args.config, args.task, trust=args.trust_model_file, **settings)
        if fold is not None:  # a new config, checked as it is made
            env = EnvConfig(cfg.env.env_id, {**cfg.env.kwargs, "sound_fold": check_fold(fold, "--sound-fold")},
                            cfg.env.max_episode_steps)
            cfg = dataclasses.replace(cfg, env=env)
        return cfg
    choice = _given(args, _CHOICE_FLAGS)
    oracle = _given(args, _CLONE_FLAGS)
    if oracle:
        how = get_recipe(choice.get("recipe", TrainChoice.recipe))
        cloning = {**how.cloning}
        if oracle.get("clone_decisions") == 0:
            cloning = {}
        elif not cloning:
            raise InputError(f"the {how.name} recipe does not clone the oracle: "
                             f"{_flags(list(oracle))} need --recipe cpu")
        else:
            cloning.update({key.removeprefix("clone_"): value for key, value in oracle.items()})
        settings["cloning"] = cloning
    return train_config(**choice, **settings)


def _resume_train(args: argparse.Namespace) -> tuple[TrainConfig, Path]:
    if args.log_dir is None:
        raise InputError("--resume needs the --log-dir of the run to continue")
    given = _given(args, _RESUME_FIXED)
    if given:
        raise InputError(
            f"--resume continues {args.log_dir} with its own settings (run.json); {_flags(given)} cannot change them"
        )
    overrides = _given(args, RESUME_OVERRIDES)
    return resumed_config(args.log_dir, trust=args.trust_model_file, **overrides), Path(args.log_dir)


def _new_log_dir(log_dir: Path) -> Path:
    if (log_dir / "run.json").exists():
        raise InputError(f"{log_dir} already holds a run: continue it with --resume, or pass another --log-dir")
    return log_dir


def _cmd_train(args: argparse.Namespace) -> int:
    if args.resume:
        cfg, log_dir = _resume_train(args)
    else:
        cfg = _train_config_from_args(args)
        log_dir = _new_log_dir(Path(args.log_dir) if args.log_dir else default_log_dir(cfg))
    check_writable(log_dir, "--log-dir", folder=True)  # before the setup, not after it
    set_threads(args.threads, env_processes(cfg))
    result = run_training(cfg, log_dir, resume=args.resume, trust_model_file=args.trust_model_file)
    print(f"TensorBoard: tensorboard --logdir {log_dir / 'tb'}")
    print(f"trained in {result.seconds / 60:.1f} min")
    return 0


def _cmd_quickstart(args: argparse.Namespace) -> int:
    if args.resume:  # the run's own settings, whatever else is given
        if args.log_dir is None:
            raise InputError("--resume needs the --log-dir of the quickstart run to continue")
        cfg, log_dir = resumed_config(args.log_dir), Path(args.log_dir)
    else:
        names = [f.name for f in dataclasses.fields(QuickstartConfig)]
        cfg = QuickstartConfig(**_given(args, names)).train_config()
        log_dir = _new_log_dir(Path(args.log_dir) if args.log_dir else fresh_log_dir(Path("runs") / "quickstart"))
    oracle = cfg.cloning_settings()
    learning = f"clones the oracle on {oracle['decisions']:,} decisions, {oracle['epochs']} epochs" if oracle else ""
    ppo = f"{cfg.timesteps:,} PPO steps" if cfg.timesteps else ""
    print(f"quickstart: {cfg.label} on the dynamic task ({cfg.env.scenes}) "
          f"{', then '.join(filter(None, (learning, ppo)))}; {cfg.n_envs} envs, logs in {log_dir}")
    print(f"follow it with: tensorboard --logdir {log_dir / 'tb'}")
    check_writable(log_dir, "--log-dir", folder=True)
    set_threads(args.threads, env_processes(cfg))
    result = run_training(cfg, log_dir, resume=args.resume)
    print(f"quickstart done in {result.seconds / 60:.1f} min")
    print(f"TensorBoard logs: {result.tensorboard_dir}  (tensorboard --logdir {log_dir / 'tb'})")
    print(f"model: {result.model_path}; evaluate it on the full test set with: "
          f"sb3-davnav evaluate {result.model_path} random oracle")
    return 0


# ---------------------------------------------------------------------------- evaluate, record
def _resolve_agents(names: Sequence[str], args: argparse.Namespace) -> list[str]:
    return model_files_of(names, getattr(args, "load_best", False), getattr(args, "load_last_checkpoint", False))


def _agent_specs(names: Sequence[str], args: argparse.Namespace) -> list[AgentSpec]:
    return agent_specs(
        names, device=args.device, trust=bool(getattr(args, "trust_model_file", False)), task=args.task,
        scenes=args.scenes, sound_fold=args.sound_fold, like=args.like, seed=args.seed,
    )


def _cmd_evaluate(args: argparse.Namespace) -> int:
    set_threads(args.threads, 1)
    scene_split = args.scene_split or Condition.scene_split
    conditions = [Condition(s, sc, scene_split) for sc in args.scenarios for s in args.splits]
    if args.max_episode_steps is not None:
        check_int("--max-episode-steps", args.max_episode_steps, 1)
    args.agents = _resolve_agents(args.agents, args)
    first_model = next((name for name in args.agents if name not in BASELINES), None)
    if args.output:
        output = Path(args.output)
    else:
        output = Path(first_model).parent / "evaluation" if first_model else Path("evaluation")
    check_writable(output, "--output", folder=True)  # before the evaluation, not after it
    agents = _agent_specs(args.agents, args)
    results = evaluate(agents, conditions, args.episodes, workers=worker_count(args.workers or 0),
                       max_episode_steps=args.max_episode_steps)
    try:
        paths = write_results(results, output)
    except OSError as error:
        raise InputError(f"writing the results to {output} failed ({error.strerror or error})") from None
    print("\n" + markdown_tables(results))
    print(f"results: {paths['markdown']}, {paths['csv']}, {paths['episodes']}")
    return 0


def _cmd_record(args: argparse.Namespace) -> int:
    set_threads(args.threads, 1)
    condition = Condition(**_given(args, ("sounds", "scenario", "scene_split")))
    (args.agent,) = _resolve_agents([args.agent], args)
    output = check_writable(args.output or default_output(args.agent), "--output")
    (spec,) = _agent_specs([args.agent], args)
    path, records = record_episodes(spec, condition, args.episodes, output, args.fps, not args.stochastic,
                                    episode_ids=args.episode_ids, outcome=args.outcome)
    wins = sum(r["success"] for r in records)
    outcomes = ", ".join(f"{r['episode_id']} {'success' if r['success'] else 'failed'}" for r in records)
    skipped = records[-1]["skipped"]
    left_out = f"; {skipped} other episodes played and left out" if skipped else ""
    print(f"wrote {path}: {len(records)} episodes, {int(wins)} successful (episode {outcomes}){left_out}")
    if wins == 0 and args.outcome == "any" and len(records) > 1:
        print("every recorded episode failed: --outcome success records the first successful ones, "
              "--episode-ids picks episodes of the fixed set")
    return 0


# ---------------------------------------------------------------------------- parsers
def _add_agent_env_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", help="static, dynamic (or an env id); default: the model's")
    p.add_argument("--scenes", help="replica_like or mp3d_like; default: the model's")
    p.add_argument(
        "--like",
        metavar="MODEL",
        help="env of the baselines: avnav (raw actions), avwan or davnav; default: the first model's, else avnav",
    )
    add_field_option(p, Condition, "scene_split")
    p.add_argument("--sound-fold", dest="sound_fold", metavar="FOLD",
                   help="the sound-class fold of the heard / unheard sounds: 0-4 or classic (default: the model's; "
                   "docs/guide/folds.md)")
    add_field_option(p, AgentSpec, "device")
    add_field_option(p, AgentSpec, "seed")
    add_field_option(p, AgentSpec, "trust_model_file")
    p.add_argument("--load-best", action="store_true",
                   help="of a run folder, its best_model.zip (default: its final model, as rl-zoo's enjoy)")
    p.add_argument("--load-last-checkpoint", action="store_true",
                   help="of a run folder, its newest checkpoint (rl_model_<N>_steps.zip, checkpoints/step_<N>.zip)")
    p.add_argument("--threads", type=int, help="torch threads of this process")


def _add_scenes(sub: Any) -> None:
    p = sub.add_parser("scenes", help="list scene families and splits, or draw one scene as a PNG")
    p.add_argument("--show", metavar="FAMILY/SPLIT/INDEX", help="draw this scene top-down")
    p.add_argument("--output", "-o", help="PNG path (default FAMILY-SPLIT-INDEX.png)")
    p.set_defaults(func=_cmd_scenes)


def _add_bench(sub: Any) -> None:
    p = sub.add_parser(
        "bench",
        help="speed figures (depth, audio, env, train; all of them by default), 'speed' (the small quickstart, "
        "old code against new) or the learning benchmark",
        description="Speed benchmarks ('speed': docs/speed.md), or 'learning': train the three models by the plan in "
        "sb3_davnav/benchmarks/learning/learning.yml (about 45 minutes a run), evaluate them and write "
        "docs/results.md.",
    )
    p.add_argument("what", nargs="?", default="all",
                   choices=["all", "depth", "audio", "env", "train", "speed", "learning"])
    p.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run of the speed benchmarks)")
    from sb3_davnav.benchmarks.learning import add_arguments

    group = p.add_argument_group("learning", "options of 'bench learning'")
    add_arguments(group)
    from sb3_davnav.benchmarks import speed

    speed.add_arguments(p.add_argument_group("speed", "options of 'bench speed': the small quickstart, old and new"))
    p.set_defaults(func=_cmd_bench)


def _add_soak(sub: Any) -> None:
    p = sub.add_parser(
        "soak",
        help="many env steps in one process over many scenes, sounds and configurations, "
        "printing resident memory and open files",
        description="A leak check: random agents step envs of every configuration in turn (a new env every "
        "--block steps); memory should stay flat once the caches have filled, and no file stays open.",
    )
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps (decisions) in all (default 1,000,000)")
    p.add_argument("--report-every", type=int, default=50_000, dest="report_every",
                   help="print a line every N steps (default 50,000)")
    p.add_argument("--block", type=int, default=2_000,
                   help="steps per env before the next configuration (default 2,000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random agent and episodes (default 0)")
    p.add_argument("--workers", type=int, default=1,
                   help="soak in N processes at once, as N env workers (SubprocVecEnv) would: RSS per worker")
    p.add_argument("--cache-mb", type=float, dest="cache_mb",
                   help="the cache budget per process, MiB (default: SB3_DAVNAV_CACHE_MB, else "
                   f"{DEFAULT_CACHE_MB:g})")
    p.set_defaults(func=_cmd_soak)


def _add_train(sub: Any) -> None:
    p = sub.add_parser(
        "train",
        help="train AV-Nav, AV-WaN or DAV-Nav (TensorBoard logs, checkpoints, --resume, final table)",
        description="Train an agent with DAVNavPPO by a training recipe (--recipe: cpu, the default, clones the "
        "shortest-path oracle and may go on with PPO; thesis is the thesis's PPO exactly); or an rl-zoo YAML "
        "with --config.",
    )
    for name in _CHOICE_FLAGS:
        add_field_option(p, TrainChoice, name, *(("--complex",) if name == "complex_scenarios" else ()))
    p.add_argument(
        "--config", help="an rl-zoo hyperparameter YAML (zoo_configs/*.yml) instead of --model/--profile/..."
    )
    cpu, thesis = RECIPES["cpu"], RECIPES["thesis"]
    p.add_argument("--clone-decisions", type=int, dest="clone_decisions",
                   help="decisions recorded for cloning the oracle before PPO; 0: none "
                   f"(default the recipe's: cpu {cpu.cloning['decisions']:,}, thesis none)")
    p.add_argument("--clone-epochs", type=int, dest="clone_epochs",
                   help=f"epochs of cloning the oracle (default the recipe's: cpu {cpu.cloning['epochs']})")
    p.add_argument("--clone-rounds", type=int, dest="clone_rounds",
                   help="DAgger rounds over the --clone-decisions: from the second on the learner acts and the "
                   "oracle labels its states (default 1: plain behaviour cloning)")
    p.add_argument("--clone-learner-horizon", type=int, dest="clone_learner_horizon", metavar="DECISIONS",
                   help="in DAgger's rounds, the oracle takes over an episode after the learner's first DECISIONS "
                   "(default 0: never)")
    recipe_defaults = {
        "timesteps": f"the recipe's: cpu {cpu.timesteps:,}, thesis {thesis.timesteps:,}",
        "n_envs": f"the recipe's: cpu {cpu.n_envs}, thesis {thesis.n_envs}",
    }
    for name in _RUN_FLAGS[:5]:
        add_field_option(p, TrainConfig, name, default_text=recipe_defaults.get(name))
    p.add_argument("--init-policy", dest="init_policy", metavar="MODEL",
                   help="start from the policy of this model file or run folder (e.g. RUN/cloned.zip of a run "
                   "that cloned the oracle) instead of cloning: PPO fine-tuning, with --timesteps")
    p.add_argument("--log-dir", help="the run's folder (default runs/MODEL-TASK-SCENES-PROFILE)")
    p.add_argument("--resume", action="store_true", help="continue the run in --log-dir from its newest checkpoint")
    p.add_argument("--trust-model-file", action="store_true",
                   help="with --resume: load a checkpoint that needs unpickling, and a run.json (or with --config "
                   "a zoo file) naming classes outside sb3-davnav's, SB3's, sb3-contrib's, torch.nn's and "
                   "Gymnasium's; both can run any code")
    for name in _RUN_FLAGS[5:]:
        add_field_option(p, TrainConfig, name)
    p.add_argument("--threads", type=int, help="torch threads of the training process")
    p.set_defaults(func=_cmd_train)


def _add_evaluate(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="evaluate models and the random/oracle baselines on the fixed episode sets (Markdown, CSV, JSON)",
        description="Deterministic evaluation; a table in the thesis layout "
        "(SPL/SR/SNA static, DSPL/SR/DSNA dynamic).",
    )
    p.add_argument("agents", nargs="+", metavar="AGENT",
                   help="MODEL.zip, a run folder (rl-zoo's logs/ALGO/ENV_ID_N, or logs/ALGO/ENV_ID for the "
                   "latest run; sb3-davnav train's), random or oracle")
    _add_agent_env_options(p)
    p.add_argument("--splits", nargs="+", default=list(SOUNDS), help="sound splits: heard unheard (default both)")
    p.add_argument("--scenarios", nargs="+", default=[Condition.scenario],
                   help=f"clean and/or complex audio (default {Condition.scenario})")
    p.add_argument("--episodes", type=int,
                   help="the first N episodes of each fixed set (default all: val 500, test 1000)")
    p.add_argument("--workers", type=int, help="parallel processes (default: one per core)")
    p.add_argument("--max-episode-steps", type=int, metavar="N",
                   help="truncate every episode at N decisions (default: none, the task's 500 primitive steps, "
                   "whatever the model trained with); the tables say so")
    p.add_argument("--output", "-o", help="folder of results.md/csv and episodes.json (default: MODEL_DIR/evaluation)")
    p.set_defaults(func=_cmd_evaluate)


def _add_compare(sub: Any) -> None:
    from sb3_davnav.benchmarks.compare import add_arguments

    p = sub.add_parser(
        "compare",
        help="an evaluated agent against a kept run of the learning benchmark, paired on the same episodes",
        description="The agent (a run folder, an episodes.json, or a model zip evaluated on the kept run's "
        "episodes) minus the kept run (--against), per condition both played: SR and SPL/DSPL with the "
        "report's paired 95 % intervals.",
    )
    add_arguments(p)
    p.set_defaults(func=_cmd_compare)


def _cmd_compare(args: argparse.Namespace) -> int:
    from sb3_davnav.benchmarks import compare

    compare.main(args)
    return 0


def _add_record(sub: Any) -> None:
    p = sub.add_parser("record", help="write an mp4 (or GIF) of episodes from the top-down view")
    p.add_argument("agent", metavar="AGENT", help="MODEL.zip, a run folder (as for evaluate), random or oracle")
    _add_agent_env_options(p)
    add_field_option(p, Condition, "sounds")
    add_field_option(p, Condition, "scenario")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help=f"episodes to record (default {DEFAULT_EPISODES}: the fixed set's first ones)")
    p.add_argument("--episode-ids", type=int, nargs="+", metavar="ID",
                   help="record these episodes of the fixed set (ids as in evaluate's episodes.json)")
    p.add_argument("--outcome", choices=OUTCOMES, default="any",
                   help="keep only episodes that end in success (or failure), playing on until there are "
                   f"--episodes of them (at most {SEARCH_EPISODES} played); default any")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS,
                   help=f"frames (decisions) per second (default {DEFAULT_FPS:g})")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the most likely ones")
    p.add_argument("--output", "-o", help=".mp4 or .gif (default MODEL.mp4, or .gif without imageio-ffmpeg)")
    p.set_defaults(func=_cmd_record)


def _add_quickstart(sub: Any) -> None:
    p = sub.add_parser(
        "quickstart",
        help="the README's main job: a short train of the small DAV-Nav on the dynamic task, then its table",
    )
    add_field_option(p, QuickstartConfig, "decisions")
    add_field_option(p, QuickstartConfig, "epochs")
    add_field_option(p, QuickstartConfig, "timesteps")
    add_field_option(p, QuickstartConfig, "n_envs")
    add_field_option(p, QuickstartConfig, "final_episodes", "--episodes", metavar="EPISODES")
    add_field_option(p, QuickstartConfig, "eval_episodes")
    add_field_option(p, QuickstartConfig, "workers")
    p.add_argument("--log-dir", help="the run's folder (default runs/quickstart, or the next free runs/quickstart-N)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted quickstart in --log-dir")
    add_field_option(p, QuickstartConfig, "device")
    add_field_option(p, QuickstartConfig, "seed")
    p.add_argument("--threads", type=int, help="torch threads of the training process")
    p.set_defaults(func=_cmd_quickstart)


def _cmd_tune(args: argparse.Namespace) -> int:
    from sb3_davnav.training import tune

    return tune.run_from_args(args)


def _add_tune(sub: Any) -> None:
    from sb3_davnav.training import tune

    p = sub.add_parser(
        "tune",
        help="a hyperparameter sweep on Optuna (processes sharing --storage share one study)",
        description="Optuna trials of PPO's settings for one model (its profile kept), pruned on the "
        "navigation evaluation (SPL/DSPL on validation episodes). --storage is any Optuna RDB URL: "
        "sqlite for one machine, postgresql://USER:PASSWORD@HOST/DB for many.",
    )
    tune.add_arguments(p)
    p.set_defaults(func=_cmd_tune)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``sb3-davnav`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog="sb3-davnav",
        description="Audio-visual navigation toward static and moving sound sources (SB3).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_scenes, _add_bench, _add_soak, _add_train, _add_evaluate, _add_compare, _add_record,
                _add_quickstart, _add_tune):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sb3-davnav`` with ``argv`` (default: the process's arguments); returns the exit
    code: 0, 2 for a user error (one line on stderr), 130 when interrupted."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DAVNavError as err:
        print(f"sb3-davnav {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sb3-davnav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
