"""The results pages, made from the make targets' outputs (`make results`): each page is its target's
own report (Markdown), its figures (PNG) and the commit that made them. No number on these pages is
typed by hand; a page whose outputs are absent is kept as it was, and the command says so.

Usage: python docs/results/make_pages.py [RUNS]   (RUNS: where the targets wrote, default runs/)

Also rewrites the README's headline block (between its `<!-- results -->` markers) from the same
outputs.
"""

import csv
import json
import re
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGES = ROOT / "docs" / "results"


@dataclass(frozen=True)
class Result:
    page: str  # docs/results/<page>.md
    title: str
    command: str  # the make target that writes it
    report: str  # the report's Markdown, under RUNS
    intro: str  # what the target does, in a sentence (no numbers)
    figures: tuple[str, ...] = ()  # PNGs under RUNS


RESULTS = (
    Result(
        "paper",
        "The paper",
        "make paper",
        "paper/report.md",
        "The paper's Tables 2-6 and Figures 7-16 rebuilt, every number beside the published one.",
        tuple(f"paper/figures/figure{i}.png" for i in range(7, 17)),
    ),
    Result(
        "sim2real",
        "Sim-to-real",
        "make sim2real",
        "sim2real/report.md",
        "Every real run of the authors replayed under the ideal plant, the plant identified on the other "
        "runs (open-loop fit) and the closed-loop fit, with calibrated intervals.",
    ),
    Result(
        "studies",
        "Tuning studies",
        "make studies",
        "studies/report/comparison.md",
        "SNPD's EKF, the PID's gains and the PID with velocity feedforward's (pid-ff) tuned on the circle, "
        "each across the ideal plant, a 0.1 s actuator lag and the plant identified from the real youBot (a "
        "trial scored by the worst), then checked on the rose (held out) against the paper's settings; the "
        "tuned three under the lag and the identified plant follow (their comparison is "
        "`runs/studies/robustness`).",
        ("studies/report/groups.png",),
    ),
    Result(
        "robustness",
        "Robustness",
        "make robustness",
        "robustness/report/comparison.md",
        "SNPD against the paper's PID (pid-paper) and the PID with velocity feedforward tuned by the study "
        "itself across the three conditions (pid-ff) on the sinusoid under the paper's three conditions (ideal, "
        "rough floor, rough floor and load), 20 seeds each.",
        ("robustness/report/groups.png", "robustness/report/response.png", "robustness/report/tracking.png"),
    ),
    Result(
        "dynamics",
        "Dynamics",
        "make dynamics",
        "dynamics/report/comparison.md",
        "SNPD against the paper's PID (pid-paper) and the PID with velocity feedforward tuned under this "
        "plant by the study itself (pid-ff) on the rose under the dynamics plant (MuJoCo, gravity, the "
        "default servos, the youBot's rated torque limits) with payloads from 0 to 1 kg at the tool point, "
        "20 paired seeds each.",
        ("dynamics/report/against-dynamics-payload-mass.png", "dynamics/report/groups.png"),
    ),
    Result(
        "rl",
        "Reinforcement learning",
        "make rl",
        "rl/report/report.md",
        "PPO from scratch and PPO residuals on SNPD and on the PID with feedforward, several training seeds "
        "each, trained on the rose and evaluated beside SNPD, the PID with feedforward and the paper's PID on "
        "the rose and held-out trajectories; the statistics are over training seeds.",
        ("rl/report/training.png",),
    ),
)


def commit_of(folder: Path) -> str:
    """The git revision the outputs were made at: the first run.json's under the folder."""
    for record in sorted(folder.rglob("run.json")):
        try:
            git = json.loads(record.read_text()).get("git") or {}
        except (OSError, ValueError):
            continue
        if git.get("revision"):
            return git["revision"][:7] + (" (with uncommitted changes)" if git.get("dirty") else "")
    return "unknown"


def demoted(markdown: str) -> str:
    """The report's headings one level down (the page has its own title), its first title dropped."""
    lines = markdown.splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    out, fenced = [], False
    for line in lines:
        if line.startswith("```"):
            fenced = not fenced
        out.append("#" + line if not fenced and re.match(r"^#{1,5} ", line) else line)
    return "\n".join(out).strip() + "\n"


def make_page(result: Result, runs: Path, pages: Path = PAGES) -> str | None:
    report = runs / result.report
    if not report.is_file():
        return None
    folder = runs / result.report.split("/")[0]
    images = pages / result.page
    shutil.rmtree(images, ignore_errors=True)
    images.mkdir(parents=True)
    inline = set()  # the report's own images (the answer's figures): copied beside the page, shown where they are

    def image(match: re.Match) -> str:
        source = report.parent / match.group(2)
        if source.suffix.lower() != ".png" or not source.is_file():
            return ""  # a link into the report's folder that the site does not hold
        shutil.copyfile(source, images / source.name)
        inline.add(source.name)
        return f"![{match.group(1)}]({result.page}/{source.name})"

    body = re.sub(r"!\[([^\]]*)\]\(((?!https?:)[^)]*)\)", image, demoted(report.read_text()))
    body = re.sub(r"(?<!!)\[([^\]]+)\]\((?!https?:|#|" + re.escape(result.page) + r"/)[^)]*\)", r"\1", body)
    figure_lines = []
    for figure in result.figures:
        source = runs / figure
        if source.is_file() and source.name not in inline:
            shutil.copyfile(source, images / source.name)
            figure_lines.append(f"![{source.stem}]({result.page}/{source.name})")
    text = [
        f"# {result.title}",
        "",
        f"{result.intro}",
        "",
        f"Made by `{result.command}` at commit {commit_of(folder)}, from `runs/{result.report}`; "
        "`make results` regenerates this page from it.",
        "",
    ]
    if figure_lines:
        text += ["## Figures", "", *figure_lines, ""]
    text += ["## The report", "", body]
    return "\n".join(text)


def bench_sections(page: str) -> dict[str, str]:
    """A Speed page's sections by script ("benchmarks/bench_loop.py": its Markdown, heading included)."""
    parts = re.split(r"^(?=## )", page, flags=re.MULTILINE)[1:]
    return {part.splitlines()[0][3:].strip(): part.rstrip("\n") + "\n\n" for part in parts}


def bench_page(runs: Path, previous: str = "") -> str | None:
    """The Speed page from runs/bench/*.json; a script with no record there keeps its section of the
    previous page (a user who ran one script does not lose the others' figures)."""
    records = sorted((runs / "bench").glob("*.json"))
    if not records:
        return None
    sections = bench_sections(previous)
    for path in records:
        record = json.loads(path.read_text())
        sections[record["script"]] = "\n".join(
            [
                f"## {record['script']}",
                "",
                f"Commit {record['commit']}, {record['date']}, {record['machine']}.",
                "",
                "```text",
                *(line["text"] for line in record["lines"]),
                "```",
                "",
                "",
            ]
        )
    intro = (
        "# Speed\n\nWhat `make bench` printed, script by script, with the targets it prints beside its figures. "
        "`make results` regenerates this page from `runs/bench/*.json`. Where the time goes, and why "
        "missed targets stay missed: [Where the time goes](../design/performance.md).\n\n"
    )
    return (intro + "".join(sections[script] for script in sorted(sections))).rstrip("\n") + "\n"


def not_made(title: str, command: str, outputs: str) -> str:
    return (
        f"# {title}\n\nThis page is made from `{outputs}`, which `{command}` writes; it has not been made "
        f"yet. Run `{command}`, then `make results`.\n"
    )


def index_page() -> str:
    rows = ["| page | made by | outputs |", "|---|---|---|"]
    for result in RESULTS:
        rows.append(f"| [{result.title}]({result.page}.md) | `{result.command}` | `runs/{result.report}` |")
    rows.append("| [Speed](bench.md) | `make bench` | `runs/bench/*.json` |")
    return "\n".join(
        [
            "# Results",
            "",
            "Each page here is a make target's own output: its report, its figures and the commit that made "
            "it. `make results` regenerates them (after the targets have run); nothing on them is typed by "
            "hand.",
            "",
            *rows,
            "",
        ]
    )


def paper_digits(report: Path) -> tuple[int, int]:
    """(equal, total): the deterministic rows' numbers (no seed study behind them) whose printed digits
    equal the published ones, read from the paper report's tables."""
    equal = total = 0
    for line in report.read_text().splitlines():
        cells = [c.strip() for c in line.split("|")]
        if len(cells) < 10 or cells[1] in ("measure", "---") or cells[7] not in ("equal", "differ"):
            continue
        if "over 20 seeds" in cells[8]:
            continue
        total += 1
        equal += cells[7] == "equal"
    return equal, total


def sim2real_figures(prediction: Path, plant: str = "closed") -> tuple[int, int, int, int]:
    """(RMS ratios within 25 %, of how many; measured values inside the widened interval, of how many)
    for one plant of sim2real's prediction.csv."""
    rows = [r for r in csv.DictReader(prediction.open()) if r["plant"] == plant]
    rms = [r for r in rows if r["metric"] == "rms"]
    within = sum(abs(float(r["ratio"]) - 1) <= 0.25 for r in rms)
    covered = sum(r["within_total"] == "true" for r in rows)
    return within, len(rms), covered, len(rows)


def bench_figures(path: Path) -> dict[str, float]:
    """A bench script's named figures (runs/bench/<script>.json), {} when it has not run."""
    if not path.is_file():
        return {}
    record = json.loads(path.read_text())
    return {name: f["value"] for line in record["lines"] for name, f in line["figures"].items()}


DIVERGED = float("inf")  # a finished group none of whose seeds finished ok


def _mean_rms(group: Path) -> float | None:
    """A seed group's RMS averaged over its seeds and the three axes (m): DIVERGED where the group is done
    (its seeds.json) but no seed finished, None where it has not been run."""
    table = group / "aggregate.csv"
    if not table.is_file():
        return DIVERGED if (group / "seeds.json").is_file() else None
    for row in csv.DictReader(table.open()):
        if row["metric"] == "rms" and row["stat"] == "mean":
            return sum(float(row[f"e_{a}"]) for a in "xyz") / 3
    return None


BASELINES = ("pid-ff", "pid-paper")  # the tuned PID with feedforward first, then the paper's


def against_baselines(rms: dict[str, dict], conditions: list, said, baselines=BASELINES) -> list[str]:
    """Per baseline, at how many conditions SNPD's mean RMS is below it, with the middle condition's two
    values and where the baseline's deterministic run diverged; said(condition) names one ("0.5 kg").

    Args:
        rms: controller -> condition -> mean RMS (m), DIVERGED, or None (not run).
        conditions: the conditions, in order.
        baselines: the controllers SNPD is counted against, the strong one first.
    """
    out = []
    for c in baselines:
        pairs = [(k, rms["snpd"].get(k), rms.get(c, {}).get(k)) for k in conditions]
        pairs = [(k, s, v) for k, s, v in pairs if s is not None and v is not None]  # both run
        if not pairs:
            continue
        fell = [k for k, _, v in pairs if v == DIVERGED]
        wins = sum(1 for _, s, v in pairs if s < v)  # a diverged PID counts as SNPD's
        both = [(k, s, v) for k, s, v in pairs if s != DIVERGED and v != DIVERGED]
        text = f"SNPD's mean RMS is below {c}'s at {wins} of {len(pairs)}"
        if both:
            k, s, v = both[len(both) // 2]
            text += f" ({s * 1e3:.3g} mm against {v * 1e3:.3g} mm at {said(k)})"
        if fell:
            text += f"; {c}'s deterministic run diverged at {', '.join(said(k) for k in fell)}"
        out.append(text)
    return out


def dynamics_answer(runs: Path) -> str | None:
    """make dynamics' answer in one sentence, from its groups (rose-<controller>-<mass>kg)."""
    folder = runs / "dynamics"
    name = {}  # mass -> how the folders spell it (1.0kg, 0.25kg)
    for d in folder.glob("rose-snpd-*kg"):
        if m := re.fullmatch(r"rose-snpd-([0-9.]+)kg", d.name):
            name[float(m.group(1))] = m.group(1)
    masses = sorted(name)
    if not masses:
        return None
    rms = {c: {m: _mean_rms(folder / f"rose-{c}-{name[m]}kg") for m in masses} for c in ("snpd", *BASELINES)}
    parts = against_baselines(rms, masses, lambda m: f"{m:g} kg")
    return (
        f"- **Under dynamics** (MuJoCo, rated torque limits, {masses[0]:g}-{masses[-1]:g} kg at the tool, "
        f"{len(masses)} payloads): " + "; ".join(parts) + " ([results](docs/results/dynamics.md), `make dynamics`)."
    )


def studies_answer(runs: Path) -> str | None:
    """make studies' answer in one sentence, from its tuned groups (<condition>-<controller>-tuned): the
    tuned SNPD against the tuned PID with feedforward first, then the tuned PID, on the rose, under the
    lag and under the identified plant."""
    folder = runs / "studies"
    conditions = [k for k in ("rose", "lag", "real") if (folder / f"{k}-snpd-tuned").is_dir()]
    names = {"snpd": "snpd", "tuned pid-ff": "pid-ff", "tuned pid": "pid"}
    rms = {c: {k: _mean_rms(folder / f"{k}-{n}-tuned") for k in conditions} for c, n in names.items()}
    said = {"rose": "the rose", "lag": "a 0.1 s lag", "real": "the identified plant"}
    parts = against_baselines(rms, conditions, said.get, baselines=("tuned pid-ff", "tuned pid"))
    if not parts:
        return None
    return (
        f"- **Tuned against tuned** ({len(conditions)} conditions: {', '.join(said[k] for k in conditions)}): "
        + "; ".join(parts).replace("SNPD's", "the tuned SNPD's")
        + " ([results](docs/results/studies.md), `make studies`)."
    )


def robustness_answer(runs: Path) -> str | None:
    """make robustness' answer in one sentence, from its groups (<controller>-<condition>)."""
    folder = runs / "robustness"
    conditions = [k for k in ("ideal", "floor", "load") if (folder / f"snpd-{k}").is_dir()]
    rms = {c: {k: _mean_rms(folder / f"{c}-{k}") for k in conditions} for c in ("snpd", *BASELINES)}
    parts = against_baselines(rms, conditions, lambda k: k)
    if not parts:
        return None
    return (
        f"- **Robustness** (the sinusoid under {', '.join(conditions)}, {len(conditions)} conditions): "
        + "; ".join(parts)
        + " ([results](docs/results/robustness.md), `make robustness`)."
    )


def headline(runs: Path, previous: Sequence[str] = ()) -> list[str]:
    """The README's headline lines, each computed from a file the targets wrote. A line whose file is
    absent keeps its line from `previous` (the README's block as it was), as its page is kept; one whose
    file is there but says nothing to headline (bench_rl.json without the rl extra's figure) goes."""
    made = computed_lines(runs)
    sources = {result.page: result.report for result in RESULTS} | {"sim2real": "sim2real/prediction.csv"}
    sources["bench"] = "bench/bench_rl.json"
    lines = []
    for page in (*(result.page for result in RESULTS[:2]), "bench", *(result.page for result in RESULTS[2:])):
        link = f"(docs/results/{page}.md)"
        kept = None if (runs / sources[page]).is_file() else next((old for old in previous if link in old), None)
        if line := made.get(page, kept):
            lines.append(line)
    return lines


def computed_lines(runs: Path) -> dict[str, str]:
    """The headline lines the outputs in `runs` give, by the results page each links to."""
    lines = {}
    report = runs / "paper" / "report.md"
    if report.is_file():
        equal, total = paper_digits(report)
        lines["paper"] = (
            f"- **The paper reproduced:** {equal} of {total} published numbers of its deterministic rows "
            "equal in every printed digit; the seed studies' rows beside their seeds' spread "
            "([results](docs/results/paper.md), `make paper`)."
        )
    prediction = runs / "sim2real" / "prediction.csv"
    if prediction.is_file():
        within, rms, covered, values = sim2real_figures(prediction)
        lines["sim2real"] = (
            f"- **The real youBot predicted:** held out, {within} of {rms} run-axes' RMS within 25 % under the "
            f"closed-loop fit, its widened 90 % interval holding {covered} of {values} measured values "
            "([results](docs/results/sim2real.md), `make sim2real`)."
        )
    learning = bench_figures(runs / "bench" / "bench_rl.json")
    if "ppo_recipe_env_steps_per_s" in learning:
        lines["bench"] = (
            f"- **Learning beside torch:** the PPO recipe trains at {learning['ppo_recipe_env_steps_per_s']:,.0f} "
            "env-steps/s here; beside 2 busy processes the vector env's default keeps "
            f"{learning['vector_env_contended_default_over_one_thread']:.2f} of its 1-thread speed "
            "([speed](docs/results/bench.md), `make bench`)."
        )
    for page, answer in (
        ("studies", studies_answer(runs)),
        ("robustness", robustness_answer(runs)),
        ("dynamics", dynamics_answer(runs)),
    ):
        if answer:
            lines[page] = answer
    for result in RESULTS[2:]:
        if (runs / result.report).is_file() and result.page not in lines:
            lines[result.page] = f"- [{result.title}](docs/results/{result.page}.md): `{result.command}`."
    return lines


def main(runs: Path, pages: Path = PAGES, readme: Path = ROOT / "README.md") -> int:
    made, kept = {}, []
    for result in RESULTS:
        page = make_page(result, runs, pages)
        if page is None:
            kept.append(f"{result.page}.md (no runs/{result.report}: run {result.command})")
            if not (pages / f"{result.page}.md").exists():
                made[result.page] = not_made(result.title, result.command, f"runs/{result.report}")
        else:
            made[result.page] = page
    bench = bench_page(runs, (pages / "bench.md").read_text() if (pages / "bench.md").is_file() else "")
    if bench is None:
        kept.append("bench.md (no runs/bench/*.json: run make bench)")
        if not (pages / "bench.md").exists():
            made["bench"] = not_made("Speed", "make bench", "runs/bench/*.json")
    else:
        made["bench"] = bench
    for name, text in made.items():
        (pages / f"{name}.md").write_text(text)
    (pages / "index.md").write_text(index_page())
    text = readme.read_text()
    start, end = "<!-- results -->\n", "<!-- /results -->"
    if start in text and end in text:
        before, rest = text.split(start, 1)
        block, after = rest.split(end, 1)
        readme.write_text(before + start + "\n".join(headline(runs, block.splitlines())) + "\n" + end + after)
    for name in made:
        print(f"docs/results/{name}.md: made")
    for line in kept:
        print(f"docs/results/{line}: kept as it was")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "runs"))
