"""The leaderboard: per setting, methods ranked by final return with CIs and rank uncertainty.

``python -m suites leaderboard RUN_DIR [RUN_DIR ...] [--out DIR]`` writes ``leaderboard.md``,
``leaderboard.csv`` and ``leaderboard.html``. Per (setting, method): mean and IQM of the per-seed
final return (the greedy evaluation after the last training episode, or the training curve's final
window for runs made before the checkpoints; fixed policies: their mean evaluation return), a 95% bootstrap CI of
the mean, the rank distribution over bootstrap resamples of the seeds (mean rank and
P(rank 1)), the compute it took (env steps, wall time, machine) and the demonstrations it used.
Several run folders are pooled; a (setting, method, seed) present twice is an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from suites.analysis import stats
from suites.analysis.html import markdown_to_html
from suites.analysis.metrics import per_seed_evals, per_seed_metrics
from suites.analysis.tables import markdown_table
from suites.definition.protocol import FINAL_EPISODES
from suites.definition.registry import extended, load_methods, load_tasks, noise_names
from suites.store.phases import checkpoint_rows, fixed_policy_rows, noise_rows, training_rows
from suites.store.runs import SETTING_COLUMNS, RunDirError, read_manifest, read_records

N_BOOT = 2000
SEED = 0


def collect(run_dirs: list[Path]) -> tuple[pd.DataFrame, dict]:
    """Per-seed final returns of every run folder, with each run's cost and demonstration use."""
    frames, costs = [], {}
    for run_dir in run_dirs:
        manifest = read_manifest(run_dir, require=("suite",))
        with extended(manifest["suite"].get("definitions")):  # a suite file's own tasks and methods
            tasks, methods = load_tasks(), load_methods()
        records = read_records(run_dir)
        machine = manifest.get("machine", {})
        for setting in manifest["suite"]["settings"]:
            name = setting["name"]
            # learners by their final greedy checkpoint (their training curve where a run has no
            # checkpoints), fixed policies by their evaluations, each noise level by its rollouts
            parts = [per_seed_metrics(training_rows(records, name), tasks[setting["task"]].solved_return,
                                      checkpoint_rows(records, name)).assign(setting=name),
                     per_seed_evals(fixed_policy_rows(records, name)), per_seed_evals(noise_rows(records, setting))]
            parts = [part for part in parts if len(part)]
            if parts:
                per = pd.concat(parts, ignore_index=True).assign(run=str(run_dir))
                frames.append(per.reindex(columns=["setting", "method", "seed", "final", "final_eval", "run"]))
            for shown in [name] + noise_names(setting):
                for method, g in records[records["setting"] == shown].groupby("method"):
                    info = methods.get(method)
                    uses_demos = info is not None and (info.needs_demos)
                    costs[(shown, method)] = {
                        **conditions(g),
                        "env_steps": int(g.groupby("seed")["env_steps"].max().sum()),
                        "wall_time_s": float(g.groupby("seed")["wall_time"].max().sum()),
                        "machine": f"{machine.get('processor', '?')} x{machine.get('cpus', '?')}",
                        "demonstrations": tasks[setting["task"]].demo_pairs if uses_demos else 0,
                    }
    if not frames:
        raise RunDirError("no records in the given run folders")
    per_seed = pd.concat(frames, ignore_index=True)
    dup = per_seed.duplicated(["setting", "method", "seed"])
    if dup.any():
        r = per_seed[dup].iloc[0]
        raise RunDirError(f"{r['run']}: setting {r['setting']}, method {r['method']}, seed {r['seed']} "
                          "is also in another run folder")
    return per_seed, costs


def conditions(rows: pd.DataFrame) -> dict[str, float]:
    """The setting columns of a setting's rows (one MDP and one protocol per setting name)."""
    return {c: float(rows[c].iloc[0]) for c in SETTING_COLUMNS}


def conditions_text(row) -> str:
    """What a setting changes from the task's default MDP with dense reward and no noise, in words
    (``sparse reward T = 25, pole_length 3``)."""
    from suites.envs.cartpole import PHYSICS

    parts = []
    if pd.notna(row.get("reward_T")):
        parts.append(f"sparse reward T = {row['reward_T']:g}")
    if row.get("noise_phi", 0) > 0:
        parts.append(f"observation noise Phi = {row['noise_phi']:.2f}")
    parts += [f"{name} {row[name]:g}" for name, (default, _) in PHYSICS.items()
              if pd.notna(row.get(name)) and row[name] != default]
    return ", ".join(parts) or "the task's default MDP, dense reward, no noise"


def bootstrap_ranks(values: dict[str, np.ndarray], n_boot: int = N_BOOT, seed: int = SEED) -> dict[str, np.ndarray]:
    """Rank of each method in each bootstrap resample of its seeds: 1 + the number of methods with a
    strictly higher mean, so tied methods share a rank (two perfect policies are both first)."""
    rng = np.random.default_rng(seed)
    names = list(values)
    means = np.stack([
        values[m][rng.integers(0, len(values[m]), size=(n_boot, len(values[m])))].mean(axis=1) for m in names])
    ranks = 1 + (means[None, :, :] > means[:, None, :]).sum(axis=1)
    return {m: ranks[i] for i, m in enumerate(names)}


def run_methods(run_dirs: list[Path]) -> dict:
    """The methods of every run folder, a suite file's own among them (the first run's where two differ)."""
    out = {}
    for run_dir in run_dirs:
        with extended(read_manifest(run_dir, require=("suite",))["suite"].get("definitions")):
            out = {**load_methods(), **out}
    return out


def leaderboard(per_seed: pd.DataFrame, costs: dict, methods: dict | None = None) -> pd.DataFrame:
    """``methods``: labels and kinds (default: the package's)."""
    methods = load_methods() if methods is None else methods
    rows = []
    for setting, g in per_seed.groupby("setting", sort=True):
        # like with like: greedy returns when every method of the setting has them (runs made before
        # the evaluation checkpoints have only the training curve)
        greedy = "final_eval" in g and bool(g["final_eval"].notna().all())
        values = {m: gm["final_eval" if greedy else "final"].to_numpy(float) for m, gm in g.groupby("method", sort=True)}
        ranks = bootstrap_ranks(values)
        for method, v in values.items():
            low, high = stats.bootstrap_ci(v, np.mean, N_BOOT, 0.95, SEED)
            info = methods.get(method)
            rows.append({
                "setting": setting,
                "method": method,
                "label": info.label if info else method,
                "kind": "learner" if info is None or info.trains else "fixed policy",
                "scored_by": "greedy evaluation" if greedy else f"training curve (last {FINAL_EPISODES} episodes)",
                "seeds": len(v),
                "final_mean": float(v.mean()),
                "final_iqm": float(stats.iqm(v)),
                "ci_low": low,
                "ci_high": high,
                "mean_rank": float(ranks[method].mean()),
                "p_rank1": float((ranks[method] == 1).mean()),
                **costs.get((setting, method), {}),
            })
    table = pd.DataFrame(rows)
    table = table.sort_values(["setting", "final_mean"], ascending=[True, False], kind="stable")
    table.insert(2, "rank", table.groupby("setting")["final_mean"].rank(method="min", ascending=False).astype(int))
    return table.reset_index(drop=True)


def to_markdown(table: pd.DataFrame) -> str:
    lines = ["# Leaderboard", "",
             "Per setting, methods ranked by mean final return over seeds: the greedy evaluation after the last "
             "training episode (fixed policies: their evaluation mean), or for runs without evaluation checkpoints "
             f"the last {FINAL_EPISODES} training episodes; with a 95% bootstrap CI, the IQM, and the rank's "
             f"uncertainty over {N_BOOT} bootstrap resamples of the seeds.", ""]
    for setting, g in table.groupby("setting", sort=True):
        rows = [[r["rank"], f"{r['label']}{' (fixed)' if r['kind'] == 'fixed policy' else ''}", f"{r['final_mean']:.1f}",
                 f"[{r['ci_low']:.1f}, {r['ci_high']:.1f}]", f"{r['final_iqm']:.1f}", f"{r['mean_rank']:.2f}",
                 f"{r['p_rank1']:.2f}", r["seeds"], f"{r.get('env_steps', 0):,}",
                 f"{r.get('wall_time_s', float('nan')):.0f}", r.get("machine", ""), r.get("demonstrations", 0)]
                for _, r in g.iterrows()]
        lines += [f"## {setting}", "",
                  f"Conditions: {conditions_text(g.iloc[0])}. Scored by {g['scored_by'].iloc[0]}.", "",
                  markdown_table(["rank", "method", "final (mean)", "95% CI", "IQM", "mean rank", "P(rank 1)", "seeds",
                                  "env steps", "wall time (s)", "machine", "demonstrations"], rows), ""]
    return "\n".join(lines)


def write_leaderboard(run_dirs: list[Path], out: Path, log=print) -> Path:
    run_dirs = [Path(d) for d in run_dirs]
    per_seed, costs = collect(run_dirs)
    table = leaderboard(per_seed, costs, run_methods(run_dirs))
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "leaderboard.csv", index=False, float_format="%.6g")
    md = to_markdown(table)
    (out / "leaderboard.md").write_text(md + "\n")
    (out / "leaderboard.html").write_text(markdown_to_html(md, title="RLBNK suite leaderboard"))
    log(f"leaderboard: {out / 'leaderboard.md'} ({table['setting'].nunique()} settings, {len(table)} rows)")
    return out / "leaderboard.md"
