"""Draw the two figures of ARCHITECTURE.md into ``docs/images/``.

- ``architecture.png``: the data flow protocol -> design -> session -> recording -> analysis,
  with the packages that hold each stage.
- ``layers.png``: which package may import which, rendered from
  ``tests/test_layers.py``'s ``MAY_IMPORT`` (the table the test enforces), with the
  imports the source makes today found by the same test's scanner.

Run from anywhere: ``.venv/bin/python docs/architecture_figures.py``. Rerun it after
``MAY_IMPORT`` changes or a package moves; the data-flow picture is drawn by hand below,
so check its labels against the code when you change the flow.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.patches import FancyBboxPatch, Rectangle

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
sys.path.insert(0, str(ROOT))

from tests.test_layers import MAY_IMPORT, all_imports, is_command, unit_of  # noqa: E402

PACKAGE = "#dbe8f6"
PACKAGE_EDGE = "#2c5d8f"
FILES = "#f4efe1"
FILES_EDGE = "#8a7440"
OUTSIDE = "#e6f2e2"
OUTSIDE_EDGE = "#3f7a34"
MONO = "DejaVu Sans Mono"


def box(
    ax: Axes,
    x: float,
    y: float,
    w: float,
    h: float,
    title: str,
    lines: list[str],
    *,
    face: str = PACKAGE,
    edge: str = PACKAGE_EDGE,
    title_size: float = 10.5,
    size: float = 8.2,
    dashed: bool = False,
) -> None:
    """A rounded box with a bold title and monospace lines under it (top-left aligned)."""
    ax.add_patch(
        FancyBboxPatch(
            (x, y),
            w,
            h,
            boxstyle="round,pad=0.25,rounding_size=0.8",
            facecolor=face,
            edgecolor=edge,
            linewidth=1.4,
            linestyle="--" if dashed else "-",
        )
    )
    ax.text(x + 0.6, y + h - 0.5, title, fontsize=title_size, fontweight="bold", va="top")
    ax.text(
        x + 0.6,
        y + h - 2.7,
        "\n".join(lines),
        fontsize=size,
        family=MONO,
        va="top",
        linespacing=1.35,
    )


def arrow(
    ax: Axes, start: tuple[float, float], end: tuple[float, float], *, both: bool = False
) -> None:
    """An arrow from ``start`` to ``end`` (both ways with ``both``)."""
    ax.annotate(
        "",
        xy=end,
        xytext=start,
        arrowprops={
            "arrowstyle": "<|-|>" if both else "-|>",
            "color": "#333333",
            "lw": 1.6,
            "shrinkA": 0,
            "shrinkB": 0,
            "mutation_scale": 14,
        },
    )


def data_flow() -> plt.Figure:
    fig, ax = plt.subplots(figsize=(17, 9.0))
    ax.set_xlim(0, 102)
    ax.set_ylim(0, 54)
    ax.axis("off")
    ax.text(
        1,
        53.6,
        "xvr: the data flow  protocol -> design -> session -> recording -> analysis",
        fontsize=15,
        fontweight="bold",
        va="top",
    )
    ax.text(
        1,
        50.9,
        'blue: packages (study.*, analysis)    beige: files (shipped in the wheel; "-> ..." '
        "is written under the data root ./data, $XVR_DATA_ROOT or --data-root)    "
        "green: what the participant and the experimenter use",
        fontsize=9,
        va="top",
        color="#444444",
    )

    top, height = 26.5, 20.5
    stages = [
        (1, 16, "1 Protocol", [
            "study.protocol:",
            " protocols/study.yaml",
            " -> load_protocol()",
            " -> Protocol, frozen",
            "  dataclasses checked",
            "  at load; its content",
            "  hash goes in every",
            "  session.json",
            "study.forms: answers",
            "study.scoring: tau-b",
            "study.participants",
            "study.nav: the world",
        ]),
        (20.5, 17, "2 Design (offline)", [
            "study.design:",
            "xvr design generate:",
            " layouts, the policy's",
            " drive (study.policy),",
            " ground truth (study.xai)",
            "xvr design orders:",
            " counterbalancing",
            "ledger.py: next number",
            "",
            "data/design/",
            " scenarios.json",
            "-> ledger/<study>.jsonl",
        ]),
        (41, 20, "3 Session (live)", [
            "study.server on study.sansio:",
            "launch.load_inputs, plan_for",
            "lobby.SessionLobby.start:",
            " the one start sequence",
            "plan.build_plan -> items",
            "runtime.SessionRuntime:",
            " frame -> codec.decode",
            " -> session.transition",
            "   (sans-I/O state machine)",
            " -> records, then messages",
            "xai.live.Explainer: g* and",
            " importance, every step",
        ]),
        (64.5, 17, "4 Recording", [
            "study.recording:",
            "sansio/records.py",
            " apply_record() ->",
            "writer.SessionRecorder",
            " fsynced, append-only,",
            " idempotent, resumable",
            "schema.py: the tables",
            "",
            "-> raw/<study>/Pnnn/",
            " session.json",
            " events.jsonl",
            " trials steps ... .parquet",
        ]),
        (85, 16, "5 Analysis", [
            "analysis:",
            "loading.load_study",
            " -> StudyData",
            "pipeline.analyse",
            " (pure) -> Results:",
            " exclusions, rmANOVA,",
            " robustness",
            "outputs.write_outputs",
            "",
            "-> reports/<study>/",
            " Tables I, II, figures",
            " results.md report.pdf",
        ]),
    ]  # fmt: skip
    for x, w, title, lines in stages:
        box(ax, x, top, w, height, title, lines, title_size=12, size=9.2)
    mid = top + height / 2
    for (x, w, *_), (next_x, *_) in itertools.pairwise(stages):
        arrow(ax, (x + w + 0.4, mid), (next_x - 0.4, mid))

    # below: what is shipped, what talks to the session, and the commands
    below = [
        (1, 16, 15, "Shipped (study.shipped)", FILES, FILES_EDGE, [
            "protocols/",
            " study.yaml",
            " headset-protocol.md",
            " schemas/headset/",
            " schemas/server/",
            " schemas/console/",
            "data/policy/ (TD3 actor)",
            "data/design/",
            " scenarios.json",
        ]),
        (20.5, 19, 15, "Participant's headset", OUTSIDE, OUTSIDE_EDGE, [
            "study.client: the WebXR page",
            " (Quest 3 Browser, desktop)",
            " static/js/app.js, link.js,",
            " outbox.js, world.js ...",
            "",
            "or study.sim: the virtual",
            " headset (sim/headset.py)",
            " and a simulated participant",
            " (xvr simulate, demo,",
            " headset-sim)",
        ]),
        (46, 24, 12, "Experimenter console (study.console)", OUTSIDE, OUTSIDE_EDGE, [
            "a view on the server: imports",
            " study.server, never the reverse",
            "routes.py (/, /ws/console),",
            " view.py, static/console.js",
            "wire format: schemas/console/",
        ]),
        (74, 27, 15, "Commands (the outer ring)", "#eeeeee", "#666666", [
            "study/cli.py: xvr and its COMMANDS",
            "*/cli.py, *_cli.py: one subcommand",
            " each (design, policy, xai, serve,",
            " simulate, headset-sim, analyze,",
            " power); study/demo.py: xvr demo",
            "",
            "they assemble the packages:",
            " xvr serve mounts the console",
            " on the server",
        ]),
    ]  # fmt: skip
    for x, w, h, title, face, edge, lines in below:
        box(ax, x, 4, w, h, title, lines, face=face, edge=edge, dashed=face == "#eeeeee",
            title_size=11, size=9.2)  # fmt: skip
    links = [
        ((36, 19.6), (45, 26.1), (37.8, 22.6), "right",
         "headset protocol:\nJSON over /ws/headset\n(server/endpoint.py)"),
        ((57, 16.6), (57, 26.1), (57.8, 21.6), "left", "events, controls\n(server/hub.py)"),
    ]  # fmt: skip
    for start, end, at, align, label in links:
        arrow(ax, start, end, both=True)
        ax.text(*at, label, fontsize=8.8, ha=align, va="center", style="italic")
    ax.text(
        1,
        1.6,
        "The Protocol feeds every stage. study.shipped finds the shipped files through "
        "importlib.resources (an installed wheel needs no checkout); study.data_root is the "
        "one folder everything is written under.",
        fontsize=9,
        va="center",
        color="#444444",
    )
    fig.tight_layout(pad=0.4)
    return fig


def layer_of() -> dict[str, int]:
    """Each unit's layer: 0 for a unit that imports none, else 1 + its highest import's."""
    layers: dict[str, int] = {}

    def depth(unit: str) -> int:
        if unit not in layers:
            layers[unit] = 1 + max((depth(u) for u in MAY_IMPORT[unit]), default=-1)
        return layers[unit]

    for unit in MAY_IMPORT:
        depth(unit)
    return layers


def imports_today() -> set[tuple[str, str]]:
    """(importer, imported) unit pairs the source has today (commands left out)."""
    pairs = set()
    for found in all_imports():
        source, target = unit_of(found.module), unit_of(found.imported)
        if source != target and not is_command(found.module):
            pairs.add((source, target))
    return pairs


def layer_matrix() -> plt.Figure:
    layers = layer_of()
    order = sorted(MAY_IMPORT, key=lambda u: (layers[u], u))
    used = imports_today()
    n = len(order)
    fig, ax = plt.subplots(figsize=(12.5, 10.5))
    for row, importer in enumerate(order):
        for col, imported in enumerate(order):
            y = n - 1 - row
            if imported in MAY_IMPORT[importer]:
                face = "#2c5d8f" if (importer, imported) in used else "#b9d0ea"
                ax.add_patch(Rectangle((col, y), 1, 1, facecolor=face, edgecolor="white"))
            elif importer == imported:
                ax.add_patch(Rectangle((col, y), 1, 1, facecolor="#dddddd", edgecolor="white"))
            else:
                ax.add_patch(Rectangle((col, y), 1, 1, facecolor="white", edgecolor="#eeeeee"))
    ax.set_xlim(0, n)
    ax.set_ylim(0, n)
    ax.set_aspect("equal")
    ax.set_xticks([i + 0.5 for i in range(n)])
    ax.set_xticklabels(order, rotation=60, ha="right", fontsize=9, family=MONO)
    ax.set_yticks([n - 1 - i + 0.5 for i in range(n)])
    ax.set_yticklabels([f"{u}  [{layers[u]}]" for u in order], fontsize=9, family=MONO)
    ax.tick_params(length=0)
    ax.xaxis.set_label_position("top")
    ax.set_xlabel("... may import this unit", fontsize=10, labelpad=8)
    ax.set_ylabel("this unit [its layer] ...", fontsize=10)
    for spine in ax.spines.values():
        spine.set_visible(False)
    ax.set_title(
        "Which package may import which: MAY_IMPORT in tests/test_layers.py "
        "(enforced by its tests)",
        fontsize=12,
        fontweight="bold",
        pad=36,
    )
    legend = [
        Rectangle((0, 0), 1, 1, facecolor="#2c5d8f", label="allowed, and imported today"),
        Rectangle((0, 0), 1, 1, facecolor="#b9d0ea", label="allowed, not imported today"),
        Rectangle((0, 0), 1, 1, facecolor="white", edgecolor="#999999", label="forbidden"),
    ]
    ax.legend(
        handles=legend,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=9,
        frameon=False,
    )
    ax.text(
        n + 0.3,
        n - 4.5,
        "Rows and columns in layer order:\n"
        "a unit imports only units of\n"
        "lower layers (the table has no\n"
        "cycle), so every mark is left\n"
        "of the diagonal.\n\n"
        "Not shown: command modules\n"
        "(study.cli, study.demo, *.cli,\n"
        "*_cli) may import any unit;\n"
        "only a command imports a\n"
        "command.",
        fontsize=9,
        va="top",
    )
    fig.tight_layout()
    return fig


def main() -> None:
    IMAGES.mkdir(parents=True, exist_ok=True)
    for name, draw in (("architecture.png", data_flow), ("layers.png", layer_matrix)):
        fig = draw()
        path = IMAGES / name
        fig.savefig(path, dpi=110, bbox_inches="tight", pad_inches=0.2)
        plt.close(fig)
        print(path.relative_to(ROOT))


if __name__ == "__main__":
    main()
