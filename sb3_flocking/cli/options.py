"""The command line's options of a run, built from the fields of the settings they set.

``sb3-flocking train`` and ``sb3-flocking sweep`` take one option per field of
:class:`~sb3_flocking.train_config.TrainConfig` (and the env fields it exposes,
:data:`~sb3_flocking.train_config.ENV_FIELDS`), ``sweep`` one more per field of
:class:`~sb3_flocking.sweep.SweepSettings`. An option is named after its field
(``batch_size``: ``--batch-size``) unless :data:`ALIASES` gives it another name; its help
and default come from the field. The library's messages name fields; :func:`option_names`
says them as options. Torch-free: ``--help`` loads neither torch nor SB3.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import re
import shlex
import sys
import warnings
from collections.abc import Callable, Iterable
from typing import Any

from .._deprecation import REMOVAL
from ..envs.registry import ENV_KWARGS, EPISODE_STEPS, V1_IDS, registered_id
from ..local_feedback import PACKAGE_LAWS
from ..recipes import BY_REWARD, RECIPES
from ..settings import TRAIN
from ..train_config import ENV_CHOICES, ENV_FIELDS, ENV_HELP, TrainConfig
from ..validation import finite_text, integer_text, named_text, square_swarm_text

#: Fields whose option has another name (field -> option without ``--``): the one alias
#: table. ``reward_weights[i]`` is element i of the env's ``(w_F, w_psi)``.
ALIASES: dict[str, str] = {
    "n_robots": "robots", "action_mode": "mode", "total_steps": "steps",
    "learning_rate": "lr", "action_weight": "w_action",
    "reward_weights[0]": "w_force", "reward_weights[1]": "w_align",
}
#: The help of the two options of ``reward_weights``.
_WEIGHT_HELP = {"reward_weights[0]": "w_F of eq. 6", "reward_weights[1]": "w_psi of eq. 6"}
#: How a run is kept, not what it trains: left out of a command that repeats a run.
_HOW_KEPT = frozenset({"checkpoint_every", "threads"})


# ---------------------------------------------------------------------------- value types


def argparse_type(check: Callable[[str, str], Any], label: str) -> Callable[[str], Any]:
    """An argparse ``type`` that reads its text with ``check``, one of
    :mod:`~sb3_flocking.validation`'s text checks, and says its error as argparse does
    (``argument --x: must be ...``).

    :param check: ``check(name, text)``, raising ``ValueError`` or ``TypeError``.
    :param label: what argparse calls the type.
    """

    def parse(text: str) -> Any:
        try:
            return check("", text)
        except (TypeError, ValueError) as e:
            raise argparse.ArgumentTypeError(str(e).strip()) from None

    parse.__name__ = label
    return parse


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an int >= ``low``."""
    return argparse_type(functools.partial(integer_text, low=low), f"int >= {low}")


#: An argparse ``type``: a finite number.
finite_float = argparse_type(finite_text, "finite number")
#: An argparse ``type``: a swarm size on a square lattice, the one rule of every subcommand's
#: ``--robots``.
robots = argparse_type(square_swarm_text, "swarm size")
POS, NONNEG = int_at_least(1), int_at_least(0)
#: argparse ``type``\ s of a folder, a file and a URL: an empty or blank one is refused (a path
#: would read it as the current folder, and train there).
FOLDER = argparse_type(functools.partial(named_text, what="a folder"), "folder")
FILE = argparse_type(functools.partial(named_text, what="a file"), "file")
URL = argparse_type(functools.partial(named_text, what="a URL or a file"), "URL")


class Deprecated(argparse.Action):
    """An option's former name: it stores as the new one (its ``dest``) and warns, naming
    the new option, the way the library warns of a former keyword argument."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        new = "--" + self.dest.replace("_", "-")
        warnings.warn(f"{option_string} is deprecated and will be removed in {REMOVAL}: use "
                      f"{new}", DeprecationWarning, stacklevel=2)
        print(f"{parser.prog}: warning: {option_string} is deprecated; use {new}",
              file=sys.stderr)
        setattr(namespace, self.dest, values)


def num(value: float) -> str:
    """A default as help text shows it: ``10``, ``0.2``, ``1e-4``."""
    text = f"{value:g}"
    if value and abs(value) < 1e-3 and "e" not in text:
        text = f"{value:.0e}"
    return text.replace("e-0", "e-")


def by_reward(name: str) -> str:
    """``"1 with --reward paper, 0 with --reward flocking"``: a default that follows the
    reward (:mod:`sb3_flocking.recipes`)."""
    def fmt(value: object) -> str:
        if value is None:  # the actor's rate: the same as the learning rate
            return "the learning rate's"
        if isinstance(value, bool):
            return "on" if value else "off"
        return num(value) if isinstance(value, float) else str(value)

    text = ", ".join(f"{fmt(getattr(r, name))} with --reward {reward}"
                     for reward, r in RECIPES.items())
    if name == "robot_head":  # recipes.has_robot_head: only there is there a head
        text += " in --mode individual on a grid observation, else 0"
    elif name == "noise_robot_sigma":  # only robots with gains of their own have one
        text += " in --mode individual with --noise swarm, else 0"
    elif name == "imitation":  # recipes.with_recipe: a law given, or imitates_by_default
        text = (f"on with --imitation-law; else {text} on the relative observation of a "
                "triangular sheet, else off")
    elif name == "fold_repair":  # it follows the imitation of gains per robot
        text += " with --imitation in --mode individual, else off"
    elif name == "noise_sigma":  # recipes.NOISE_SETTINGS: the recipe's noise's scale
        text += f", {num(TRAIN.noise_sigma)} with another --noise"
    return text


# ---------------------------------------------------------------------------- the options


@dataclasses.dataclass(frozen=True)
class ConfigOption:
    """One option of a settings field.

    :param field: the field: of TrainConfig, an env field of :data:`ENV_FIELDS`
        (``reward_weights[0]`` for one element), or of SweepSettings.
    :param help: the field's one-line help.
    :param kind: ``"int"``, ``"float"``, ``"str"`` or ``"bool"``.
    :param low: the lowest int allowed.
    :param choices: the names allowed.
    """

    field: str
    help: str
    kind: str
    low: int | None = None
    choices: tuple[str, ...] | None = None

    @property
    def name(self) -> str:
        """The option without ``--``, with underscores (argparse's dest)."""
        return ALIASES.get(self.field, self.field)

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def words(self, value: Any) -> list[str]:
        """The option as a command line gives ``value``: a flag on or off (``--x``,
        ``--no-x``), else the option and the value (a float to full precision)."""
        if isinstance(value, bool):
            return [self.flag if value else "--no-" + self.flag[2:]]
        return [self.flag, repr(value) if isinstance(value, float) else str(value)]

    def argparse_type(self) -> Any:
        if self.field == "n_robots":
            return robots
        if self.kind == "int":
            return int if self.low is None else int_at_least(self.low)
        return finite_float if self.kind == "float" else None


def dataclass_options(cls: type, exclude: Iterable[str] = ()) -> list[ConfigOption]:
    """An option per field of the settings dataclass ``cls`` that has a ``help``."""
    out = []
    for f in dataclasses.fields(cls):
        if f.name in exclude or "help" not in f.metadata:
            continue
        kind = str(f.type).split("|")[0].strip()
        out.append(ConfigOption(f.name, f.metadata["help"], kind, f.metadata.get("low"),
                                f.metadata.get("choices")))
    return out


def train_options(exclude: Iterable[str] = ()) -> list[ConfigOption]:
    """The options of a run: the env fields of :data:`ENV_FIELDS`, then TrainConfig's."""
    exclude = set(exclude)
    env: list[ConfigOption] = []
    for name in ENV_FIELDS:
        if name in exclude:
            continue
        if name == "reward_weights":
            env += [ConfigOption(k, h, "float") for k, h in _WEIGHT_HELP.items()]
        else:
            kind = "int" if name == "n_robots" else "str"
            env.append(ConfigOption(name, ENV_HELP[name], kind, choices=ENV_CHOICES.get(name)))
    return env + dataclass_options(TrainConfig, exclude)


def get(config: TrainConfig, field: str) -> Any:
    """The value of an option's field in ``config``."""
    if field.startswith("reward_weights["):
        return config.env.reward_weights[int(field[-2])]
    return getattr(config.env if field in ENV_FIELDS else config, field)


def default_text(config: TrainConfig, option: ConfigOption, own: Iterable[str] = ()) -> str:
    """The default of ``option`` in ``config`` as its help shows it; a field in ``own`` shows
    ``config``'s value even where the reward's recipe sets it."""
    if (option.field in BY_REWARD or option.field == "observation") and option.field not in own:
        return by_reward(option.field)
    value = get(config, option.field)
    if option.field in ENV_FIELDS or option.field.startswith("reward_weights["):
        shown = num(value) if isinstance(value, float) else str(value)
        return f"{shown}; the env's with --env" + (
            f", {ENV_KWARGS[V1_IDS[0]]['reward']} for a v1 id" if option.field == "reward" else "")
    if option.field == "episode_steps" and option.field not in own:  # follows the task
        return f"{value}; {EPISODE_STEPS[V1_IDS[0]]} with a v1 --env"
    if value is None and option.field == "imitation_law":
        return (f"the package's: {PACKAGE_LAWS[True][0]}, or {PACKAGE_LAWS[False][0]} for "
                "shared gains")
    if value is None:  # an optional setting left out
        return "none"
    if isinstance(value, bool):  # a flag
        return "on" if value else "off"
    return num(value) if isinstance(value, float) else str(value)


def add_options(parser: argparse.ArgumentParser, options: list[ConfigOption],
                defaults: dict[str, str], help: dict[str, str] | None = None) -> None:
    """Add ``options`` to ``parser``, each defaulting to None (so that what was given is
    known) with ``(default X)`` from ``defaults`` (field -> text) in its help."""
    for o in options:
        text = (help or {}).get(o.field, o.help)
        if o.field in defaults:
            text += f" (default {defaults[o.field]})"
        if o.kind == "bool" and o.field in BY_REWARD:  # on or off, else the recipe's
            parser.add_argument(o.flag, dest=o.name, action=argparse.BooleanOptionalAction,
                                default=None, help=text)
        elif o.kind == "bool":
            parser.add_argument(o.flag, dest=o.name, action="store_true", default=None, help=text)
        else:
            parser.add_argument(o.flag, dest=o.name, type=o.argparse_type(), choices=o.choices,
                                help=text)


def add_train_options(parser: argparse.ArgumentParser, defaults: TrainConfig,
                      exclude: Iterable[str] = (), help: dict[str, str] | None = None,
                      own: Iterable[str] = ()) -> None:
    """Add an option per field of a run (:func:`train_options`), defaults from ``defaults``
    (``own``: fields whose default is ``defaults``' whatever the reward)."""
    options = train_options(exclude)
    add_options(parser, options, {o.field: default_text(defaults, o, own) for o in options},
                help)


def given(args: argparse.Namespace, options: list[ConfigOption]) -> dict[str, Any]:
    """field -> value of the options given on the command line."""
    return {o.field: getattr(args, o.name) for o in options
            if getattr(args, o.name, None) is not None}


def with_options(config: TrainConfig, changes: dict[str, Any]) -> TrainConfig:
    """``config`` with the fields of :func:`given` changed (``reward_weights[i]`` too)."""
    changes = dict(changes)
    weights = list(config.env.reward_weights)
    for i in (0, 1):
        key = f"reward_weights[{i}]"
        if key in changes:
            weights[i] = changes.pop(key)
            changes["reward_weights"] = tuple(weights)
    return config.replace(**changes)


def train_command(config: TrainConfig, program: str, out: str) -> str:
    """The ``train`` command that trains ``config`` again, in ``out`` (every field that it
    trains with, floats to full precision; how the run is kept is left to the defaults)."""
    words = [program, "train", *_env_words(config)]
    for o in train_options(exclude=_HOW_KEPT):
        value = get(config, o.field)
        if value is None:  # an option left out (the package's imitation_law): its default
            continue
        words += o.words(value)
    return " ".join(map(shlex.quote, [*words, "--out", out]))


def _env_words(config: TrainConfig) -> list[str]:
    """The ``--env`` words (none for TrainConfig's default env) of a task that the env
    options (--robots, --mode, ...) turn into ``config.env``: a v1 swarm of 36 robots is
    ``--env AESFlock-v1 --robots 36`` (its physics have no options of their own)."""
    own = registered_id(config.env)
    for env_id in ([own] if own in V1_IDS else []) + [None, *V1_IDS]:
        if is_env_of(env_id, config):
            return [] if env_id is None else ["--env", env_id]
    raise ValueError(
        "no train command trains this run: its env is no --env's task changed by the options "
        f"{', '.join(ENV_FIELDS)} (a FlockConfig of other physics, spacing or noise)")


def is_env_of(env_id: str | None, config: TrainConfig) -> bool:
    """Whether ``--env env_id`` (None: none) with ``config``'s env options (--robots,
    --mode, ...) is ``config``'s env: the task a run of ``config`` was given."""
    changes = {f: getattr(config.env, f) for f in ENV_FIELDS}
    return base_config(env_id).env.replace(**changes) == config.env


def is_run_env(env_id: str, config: TrainConfig, given: dict[str, Any]) -> bool:
    """Whether ``--env env_id``, with the options ``given`` (:func:`given`), names the env
    of the run ``config``: its task (:func:`is_env_of`), and its swarm size and mode as the
    id has them unless an option gives them (``--env AESFlock100-v1`` is no 25-robot run's)."""
    own = {k: v for k, v in ENV_KWARGS[env_id].items() if k != "reward"}
    return is_env_of(env_id, config) and all(
        getattr(config.env, k) == given.get(k, v) for k, v in own.items())


def base_config(env_id: str | None, **changes: Any) -> TrainConfig:
    """The run that ``--env`` stands for (TrainConfig's defaults without it), with
    ``changes``; the options given then change it."""
    if env_id is None:
        return TrainConfig(**changes)
    return TrainConfig.for_env(env_id, **changes)


# ---------------------------------------------------------------------------- messages


def field_flags(extra: dict[str, str] | None = None) -> dict[str, str]:
    """field -> option of every settings field (``extra``: a command's own)."""
    flags = {o.field: o.flag for o in train_options()}
    flags["reward_weights"] = "--w-force/--w-align"
    from ..sweep_settings import SweepSettings

    flags |= {o.field: o.flag for o in dataclass_options(SweepSettings)}
    return flags | {f: "--" + opt.replace("_", "-") for f, opt in (extra or {}).items()}


def option_names(msg: str, extra: dict[str, str] | None = None) -> str:
    """A library message in the command line's words: a field it names at the start
    (``"n_envs must be ..."``), as ``field=value`` (``"total_steps=40"``) or, for a name
    with an underscore, anywhere, becomes the option (``"--n-envs must be ..."``,
    ``"--steps 40"``).

    :param extra: a command's own field -> option (without ``--``) names.
    """
    flags = field_flags(extra)
    # A sweep's settings name a trial's fields by their place: train.total_steps,
    # train.env.n_robots.
    nested = r"(?:train\.(?:env\.)?)?"
    for f, flag in sorted(flags.items(), key=lambda kv: -len(kv[0])):
        if "[" in f:
            continue
        if msg.startswith(f + " "):
            msg = flag + msg[len(f):]
        msg = re.sub(rf"(?<![\w.-]){nested}{re.escape(f)}=", flag + " ", msg)
        if "_" in f:
            msg = re.sub(rf"(?<![\w.-]){nested}{re.escape(f)}(?![\w=])", flag, msg)
    return msg
