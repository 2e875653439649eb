"""What a study found, as text: the table of its trials and its best trial's settings."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from ..train_config import TrainConfig
from .storage import SETTINGS_ATTR, stored_settings

if TYPE_CHECKING:
    import optuna

#: How the table and the log show each parameter.
LABELS = {"w_force": "w_F", "w_align": "w_psi", "w_action": "w_a", "noise_sigma": "sigma",
          "learning_rate": "lr"}


def fmt_value(name: str, v: float) -> str:
    """A drawn parameter as the table shows it."""
    return f"{v:.3g}" if name in ("noise_sigma", "learning_rate") else f"{v:.2f}"

def trials_table(study: optuna.Study) -> str:
    """A markdown table of every trial of the study, by number (see :func:`_fmt_score`)."""
    trials = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    names = [n for n in ("w_force", "w_align", "w_action", "noise_sigma", "learning_rate")
             if any(n in t.params for t in trials)]
    cols = ["trial", "state", "score", *(LABELS[n] for n in names), "flocked",
            "time to flock", "ref. return", "steps", "seconds", "worker"]
    rows = [cols]
    for t in trials:
        a = t.user_attrs
        ttf = a.get("time_to_flock")
        state = t.state.name
        retry = t.system_attrs.get("failed_trial")
        if retry is not None:
            state += f" (re-run of {retry})"
        rows.append([
            str(t.number), state, _fmt_score(t),
            *(fmt_value(n, t.params[n]) if n in t.params else "" for n in names),
            "" if "flocked" not in a else f"{a['flocked']:.2f}",
            "" if "flocked" not in a else ("never" if ttf is None else f"{ttf:.0f}"),
            "" if "reference_return" not in a else f"{a['reference_return']:.4g}",
            str(a.get("steps", "")), str(a.get("seconds", "")), str(a.get("worker", "")),
        ])
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    fmt = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    lines = [fmt(rows[0]), "| " + " | ".join("-" * w for w in widths) + " |"]
    lines += [fmt(r) for r in rows[1:]]
    return "\n".join(lines)


def _fmt_score(t: optuna.trial.FrozenTrial) -> str:
    """The score; for a pruned trial its last intermediate score, in parentheses (it was
    measured on fewer episodes, so it does not compare with the others)."""
    from optuna.trial import TrialState

    if t.state == TrialState.PRUNED:
        last = t.intermediate_values
        return f"({last[max(last)]:.6g})" if last else ""
    return "" if t.value is None else f"{t.value:.6g}"


def best_trial(study: optuna.Study) -> tuple[optuna.trial.FrozenTrial, TrainConfig] | None:
    """The best completed trial and the :class:`~sb3_flocking.train_config.TrainConfig` that
    trains it again (the study's settings with the trial's parameters, to full precision);
    None if no trial has completed yet."""
    from optuna.trial import TrialState

    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        return None
    best = study.best_trial
    settings = stored_settings(study.user_attrs.get(SETTINGS_ATTR, {}))
    return best, settings.train_config(best.params)


def best_summary(study: optuna.Study) -> str:
    """One line: the best trial, its score and its parameters."""
    found = best_trial(study)
    if found is None:
        return "best: no trial has completed yet"
    best, _ = found
    return f"best: trial {best.number}, score {best.value:.6g}: {json.dumps(best.params)}"
