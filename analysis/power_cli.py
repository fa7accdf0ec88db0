"""``xvr power``: power of each effect of the 2 x 2 within design over a range of N.

Effect sizes come from a recorded study (``DATA_DIR``: cell means and their
covariance for ``--dv``) or are given (``--means`` of None, XAI, Lidar,
XAI+Lidar with ``--sd`` and ``--r``). The analytic power is cross-checked by
Monte-Carlo simulation, from a multivariate normal with the same means and
covariance (``--model normal``) or from the simulated-participant model of
:mod:`study.sim` (``--model sim``). ``--simulate N`` runs N whole simulated
studies through the analysis instead (:mod:`analysis.power_sim_cli`). See
docs/analysis.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from analysis.apa import number
from analysis.errors import AnalysisError
from study import data_root

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from analysis.power import EffectSizes

DVS = ("tau", "SIPA", "Q7", "Q8")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "power",
        help="power of the XAI x Lidar within design over a range of N",
        description="Analytic (noncentral F) and Monte-Carlo power of each 1-df effect.",
    )
    parser.add_argument(
        "data_dir",
        type=Path,
        nargs="?",
        metavar="DATA_DIR",
        help="estimate effect sizes from this recorded study (DATA_ROOT/raw/<study>)",
    )
    parser.add_argument("--dv", choices=DVS, default="tau", help="dependent variable (default tau)")
    parser.add_argument(
        "--means",
        type=float,
        nargs=4,
        metavar=("NONE", "XAI", "LIDAR", "BOTH"),
        help="cell means instead of DATA_DIR",
    )
    parser.add_argument(
        "--sd", type=float, default=None, help="common SD of the cells (with --means)"
    )
    parser.add_argument(
        "--r", type=float, default=0.5, help="correlation between cells (with --means; default 0.5)"
    )
    parser.add_argument(
        "--n",
        type=int,
        nargs=3,
        default=(4, 60, 2),
        metavar=("MIN", "MAX", "STEP"),
        help="range of N (default 4 60 2)",
    )
    parser.add_argument(
        "--alpha", type=float, default=0.05, help="significance level (default: 0.05)"
    )
    parser.add_argument("--target", type=float, default=0.8, help="power to reach (default .8)")
    parser.add_argument(
        "--simulations",
        type=int,
        default=2000,
        help="Monte-Carlo data sets per N (default 2000; 0 = analytic only)",
    )
    parser.add_argument(
        "--model",
        choices=["normal", "sim"],
        default="normal",
        help="Monte-Carlo participants: multivariate normal or study.sim's model",
    )
    parser.add_argument("--seed", type=int, default=0, help="Monte-Carlo random seed (default: 0)")
    parser.add_argument(
        "--simulate",
        type=int,
        metavar="STUDIES",
        help="run this many whole simulated studies (seeds SEED, SEED+1, ...) through the "
        "analysis instead: the rate each effect is significant, beside the analytic power",
    )
    parser.add_argument(
        "--participants", type=int, default=24, help="participants per study (--simulate; 24)"
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (--simulate; one per core)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: reports/power)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress display")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from analysis.figures import save_figure
    from analysis.power import analytic_power, required_n, simulated_power, smallest_n

    if args.simulate is not None:
        from analysis.power_sim_cli import run_simulated

        return run_simulated(args)
    effects = _effect_sizes(args)
    low, high, step = args.n
    if not 2 <= low <= high or step < 1:
        raise AnalysisError(f"--n {low} {high} {step}: need 2 <= MIN <= MAX and STEP >= 1")
    ns = list(range(low, high + 1, step))
    analytic = analytic_power(effects, ns, args.alpha)
    table = analytic
    if args.simulations > 0:
        if args.model == "sim":
            simulated = _sim_model_power(args, ns)
        else:
            simulated = simulated_power(
                effects, ns, simulations=args.simulations, alpha=args.alpha, seed=args.seed
            )
        table = analytic.merge(
            simulated.rename(columns={"power": "power_mc", "se": "se_mc"}), on=["effect", "n"]
        )
    out = args.out or data_root.reports() / "power"
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "power.csv", index=False)
    on_grid = smallest_n(analytic, args.target)
    needed = {
        name: required_n(dz, args.target, args.alpha, max_n=_search_limit(args))
        for name, dz in effects.dz().items()
    }
    (out / "power.md").write_text(
        _markdown(table, effects, needed, on_grid, args), encoding="utf-8"
    )
    save_figure(_curve(table, args.target), out / "power_curve")
    print(f"effect sizes: {effects.source}")
    for name, dz in effects.dz().items():
        print(f"{name}: dz = {dz:.2f}; {_reach_text(needed[name], on_grid[name], dz, args)}")
    print(f"table -> {out / 'power.csv'}; curve -> {out / 'power_curve.pdf'}")
    return 0


def _reach_text(exact: int | None, grid: int | None, dz: float, args: argparse.Namespace) -> str:
    """``power .80 reached at N = 13 (exact search; on the grid 10-60 step 10: N = 20)``."""
    low, high, step = args.n
    target = number(args.target, bounded=True)
    if exact is None:
        if dz == 0:
            return f"power {target} is never reached (no effect, power stays at alpha)"
        return f"power {target} not reached by N = {_search_limit(args):,}"
    grid_text = f"N = {grid}" if grid else f"not reached by N = {high}"
    return (
        f"power {target} reached at N = {exact} (exact search; on the grid "
        f"{low}-{high} step {step}: {grid_text})"
    )


def _search_limit(args: argparse.Namespace) -> int:
    """The exact search's largest N: :data:`analysis.power.MAX_N`, or the grid's end beyond it."""
    from analysis.power import MAX_N

    return max(MAX_N, args.n[1])


def _effect_sizes(args: argparse.Namespace) -> EffectSizes:
    from analysis.power import EffectSizes

    if args.means is not None:
        if args.data_dir is not None:
            raise AnalysisError("give DATA_DIR or --means, not both")
        if args.sd is None:
            raise AnalysisError("--means needs --sd (the common SD of the four cells)")
        return EffectSizes.from_summary(args.means, sd=args.sd, r=args.r)
    if args.data_dir is None:
        raise AnalysisError("give DATA_DIR (a recorded study) or --means with --sd")
    from analysis.exclusions import ExclusionPolicy
    from analysis.loading import load_study
    from analysis.pipeline import analyse
    from study.protocol import load_protocol

    results = analyse(
        load_study(args.data_dir, with_steps=False), load_protocol(), ExclusionPolicy()
    )
    cells = results.ranking_cells if args.dv == "tau" else results.questionnaire_cells
    if args.dv not in cells:
        raise AnalysisError(f"--dv {args.dv}: not a measure of this study")
    try:
        return EffectSizes.from_cells(cells, args.dv, f"{args.dv} of {results.study}")
    except AnalysisError as exc:
        raise AnalysisError(
            f"{exc}; give planned effect sizes instead: --means NONE XAI LIDAR BOTH --sd SD "
            "(and --r R, default 0.5)"
        ) from exc


def _sim_model_power(args: argparse.Namespace, ns: list[int]) -> pd.DataFrame:
    """Monte-Carlo power with study.sim's simulated participants (slow: whole studies)."""
    import numpy as np
    import pandas as pd
    from tqdm import tqdm

    from analysis.power import CELLS, significant_share
    from study.server.opening import load_inputs
    from study.sim.calibrate import simulate_numbers
    from study.sim.inprocess import PlannedStudy
    from study.sim.participant import load_model

    column = {"tau": "tau", "SIPA": "sipa", "Q7": "q7", "Q8": "q8"}[args.dv]
    model = load_model()
    inputs = load_inputs("power")
    rows = []
    for n in tqdm(ns, desc="simulated studies", disable=args.quiet, leave=False):
        planned = PlannedStudy.of(inputs, n)
        samples = []
        for s in range(args.simulations):
            cells = simulate_numbers(model, planned, seed=args.seed * 100_003 + s)
            wide = cells.pivot_table(index="participant", columns=["xai", "lidar"], values=column)
            samples.append(wide.reindex(columns=pd.MultiIndex.from_tuples(CELLS)).to_numpy(float))
        rows += significant_share(np.stack(samples), args.alpha)
    return pd.DataFrame(rows)


def _markdown(
    table: pd.DataFrame,
    effects: EffectSizes,
    needed: dict[str, int | None],
    on_grid: dict[str, int | None],
    args: argparse.Namespace,
) -> str:
    lines = [
        f"# Power of the XAI x Lidar within design ({args.dv})",
        "",
        f"Effect sizes: {effects.source}. alpha = {args.alpha}.",
        "",
        f"| effect | dz | smallest N for power {number(args.target, bounded=True)} (exact) "
        "| on the grid |",
        "| --- | --- | --- | --- |",
    ]
    low, high, _ = args.n
    for name, dz in effects.dz().items():
        exact = needed[name] or (
            "never: no effect" if dz == 0 else f"not reached by N = {_search_limit(args):,}"
        )
        grid = on_grid[name] or f"not reached by N = {high}"
        lines.append(f"| {name} | {dz:.3f} | {exact} | {grid} |")
    lines += [
        "",
        f"The exact N is found by search over every N; the grid is N = {low} to {high} "
        f"in steps of {args.n[2]}, so its N is the first grid point at or above the exact one.",
    ]
    has_mc = "power_mc" in table
    lines += [
        "",
        "| effect | N | analytic power |" + (" Monte-Carlo (SE) |" if has_mc else ""),
        "| --- | --- | --- |" + (" --- |" if has_mc else ""),
    ]
    for row in table.itertuples():
        mc = f" {_power(row.power_mc)} ({_power(row.se_mc)}) |" if has_mc else ""
        lines.append(f"| {row.effect} | {row.n} | {_power(row.power)} |{mc}")
    return "\n".join(lines) + "\n"


def _power(value: Any) -> str:
    """A power (or its standard error) as APA prints a value that cannot exceed 1: ``.803``."""
    return number(float(value), 3, bounded=True)


def _curve(table: pd.DataFrame, target: float) -> Figure:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.0, 3.2), constrained_layout=True)
    for (name, rows), colour in zip(
        table.groupby("effect", sort=False), ("tab:blue", "tab:green", "tab:purple"), strict=False
    ):
        ax.plot(rows["n"], rows["power"], color=colour, label=f"{name} (analytic)")
        if "power_mc" in rows:
            ax.errorbar(
                rows["n"],
                rows["power_mc"],
                yerr=1.96 * rows["se_mc"],
                fmt="o",
                ms=2.5,
                color=colour,
                alpha=0.7,
                label=f"{name} (Monte-Carlo)",
            )
    ax.axhline(target, color="black", lw=0.6, ls="--")
    ax.set_xlabel("participants N")
    ax.set_ylabel("power")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    return fig
