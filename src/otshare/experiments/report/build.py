"""``build_report``: the report of a results directory, without training.

What the directory is decides the report:

* a comparison (``compare.json``, from ``otshare compare``): ``compare.md`` (:mod:`.compare`);
* one run directory (``config.json``): a short report of that run (:mod:`.single`);
* a reproduction (``sweep.json``, from ``otshare reproduce``): the requested experiments'
  sections, with the thesis's claims and verdicts, and the beyond-the-thesis section;
* any other folder of runs: the thesis sections of the thesis experiments it holds runs of,
  and the other runs compared per setting (every setting but the arm and the seed:
  :func:`setting_of`; rules x seeds, as ``otshare compare`` does).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from otshare.experiments.comparison import OUTPUT_ONLY, PER_RUN
from otshare.experiments.report import thesis, thesis_ppo
from otshare.experiments.report.beyond import WORDS, section_beyond
from otshare.experiments.report.common import (
    N_BOOT,
    REPORT_FILE,
    Doc,
    Run,
    header_end,
    jsonable,
    load_runs,
)
from otshare.experiments.report.compare import (
    build_compare_report,
    compare_sections,
    is_compare_dir,
    load_arms,
)
from otshare.experiments.report.single import single_run
from otshare.experiments.report.verdicts import VERDICTS
from otshare.experiments.sweep import SWEEP_FILE, read_record
from otshare.experiments.thesis_setup import FULL, QUICK, THESIS_EXPERIMENTS


def _in_comparison(run: Run, root: Path) -> bool:
    """Whether the run lies inside a comparison directory under ``root`` (reported there)."""
    for parent in run.path.parents:
        if parent == root or root not in parent.parents:
            break
        if is_compare_dir(parent):
            return True
    return False


def _header(doc: Doc, sweep: dict) -> None:
    m = sweep.get("machine", {})
    wall = sweep.get("wall_time_s")
    doc.add(f"- date: first started {sweep.get('first_started', sweep.get('started'))}, "
            f"last run {sweep.get('started')} to {sweep.get('finished')}",
            f"- machine: {m.get('platform')}, {m.get('processor')}, "
            f"{m.get('cpu_count')} CPUs, Python {m.get('python')}",
            f"- command: `{' '.join(sweep.get('command', []))}`",
            f"- backend: {sweep.get('backend')}, workers: {sweep.get('workers')}",
            f"- wall time: {'-' if wall is None else f'{wall / 60:.1f} min'} (last "
            f"invocation), {sweep.get('total_wall_time_s', wall or 0) / 60:.1f} min over "
            f"{sweep.get('invocations', 1)} invocation(s)"
            + (f" and {sweep['interrupted_invocations']} interrupted one(s), whose time is "
               "not counted" if sweep.get("interrupted_invocations") else "")
            + "; finished runs are skipped", "")
    failed = [o for o in sweep.get("outcomes", []) if o.get("status") == "failed"]
    if failed:
        doc.add("**Failed runs** (not in the statistics):", "")
        doc.add(*[f"- {o['name']}: {o.get('error')} (log: `{o['log']}`)" for o in failed])
        doc.add("")


PER_RUN_KEYS = PER_RUN + OUTPUT_ONLY
"""What differs between the runs of one comparison (the arm and the seed) or does not change a
run's results (TensorBoard output); every other setting of two runs compared must be equal."""


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = json.dumps(v, sort_keys=True)
    return out


def setting_of(run: Run) -> str:
    """What a run is, apart from its arm and seed: every setting but :data:`PER_RUN_KEYS` (tasks,
    groups, budget, learner and its hyper-parameters, evaluation, options), as one string. Runs
    of one setting are comparable; runs of two settings are never pooled."""
    return json.dumps({k: v for k, v in run.config.items() if k not in PER_RUN_KEYS},
                      sort_keys=True)


def _differences(settings: Sequence[str]) -> list[str]:
    """For each setting, the values of the keys in which the settings differ (``k=v, ...``)."""
    flats = [_flat(json.loads(s)) for s in settings]
    keys = sorted({k for f in flats for k in f if len({g.get(k) for g in flats}) > 1})
    return [", ".join(f"{k}={f.get(k, '-')}" for k in keys) for f in flats]


def _other_runs(doc: Doc, root: Path, runs: list[Run]) -> None:
    """Runs of no thesis experiment: one comparison per setting (:func:`setting_of`: tasks,
    budget, learner, ...), its arms x seeds; a repeated seed of an arm counted once."""
    by_setting: dict[str, list[Run]] = {}
    for r in runs:
        if r.finished:
            by_setting.setdefault(setting_of(r), []).append(r)
    differ = dict(zip(by_setting, _differences(list(by_setting)))) if len(by_setting) > 1 else {}
    for k, (setting, group) in enumerate(by_setting.items()):
        cfg = group[0].config
        tasks = group[0].tasks
        algo = cfg.get("algo", "sac")
        groups = tuple(cfg.get("groups", ()))
        doc.add(f"## Runs on {len(tasks)} task(s): {', '.join(f'`{t}`' for t in tasks)}", "",
                f"{cfg.get('total_steps')} total environment steps per run, learner {algo}"
                + (f"; these runs differ from the other sections' in: {differ[setting]}"
                   if differ.get(setting) else ""), "",
                f"{len(group)} run(s): " + ", ".join(r.name for r in group), "")
        arms, _ = load_arms(group)
        plan = {"tasks": list(tasks), "groups": list(groups)}
        compare_sections(doc, root, plan, arms, figure_prefix=f"runs{k}_" if k else "")


def _thesis_runs(doc: Doc, by_exp: dict[str, list[Run]]) -> None:
    """Keep one budget per thesis section (the most runs; on a tie the larger) and one run per
    seed and rule; move the others to ``other`` (reported as runs of their own), and say so."""
    moved = []
    for name in ("ppo-corner", "left-right", "multicolor"):
        runs = by_exp.get(name, [])
        keep, seen = [], set()
        for part in {len(r.tasks) for r in runs}:  # multicolor: per number of agents
            mine = [r for r in runs if len(r.tasks) == part]
            budgets: dict[tuple, list[Run]] = {}
            for r in mine:
                budgets.setdefault(tuple(r.config.get(b) for b in thesis.BUDGET_KEYS), []).append(r)
            best = max(budgets, key=lambda b: (sum(r.finished for r in budgets[b]),
                                               len(budgets[b]), b[0] or 0))
            for r in sorted(budgets[best], key=lambda r: str(r.path)):
                key = (r.tasks, r.config.get("sharing"), r.seed)
                if key in seen:
                    moved.append(r)  # a repeated seed: reported with the other runs
                    continue
                seen.add(key)
                keep.append(r)
            moved += [r for b, rs in budgets.items() if b != best for r in rs]
            full, quick = FULL.steps(name), QUICK.steps(name)
            if best[0] not in (full, quick):
                doc.add(f"The {name} runs here ({part} task(s)) have {best[0]} total steps, "
                        f"neither the thesis's {full} nor the quick reproduction's {quick}: "
                        "their verdicts judge that budget.", "")
        by_exp[name] = keep
    if moved:
        by_exp.setdefault("other", []).extend(moved)
        doc.add("Runs of a thesis experiment at a second budget, or repeating a seed, are not "
                "pooled with its section; they are reported among the other runs: "
                + ", ".join(r.name for r in moved), "")


def _sweep_title(experiments: Sequence[str]) -> str:
    """A sweep's title names what it ran: the thesis's experiments, beyond them, or both."""
    thesis = not experiments or any(e != "beyond" for e in experiments)
    if thesis and "beyond" in experiments:
        return "otshare: reproduction of the thesis experiments, and beyond"
    if thesis:
        return "otshare: reproduction of the thesis experiments"
    return "otshare: beyond the thesis, sharing across tasks that differ"


def build_report(sweep_dir: Path) -> Path:
    """Write the report of ``sweep_dir`` (see the module docstring) and return its path.

    Raises ``FileNotFoundError`` if the directory does not exist or holds no results.
    """
    root = Path(sweep_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root} does not exist or is not a directory")
    if is_compare_dir(root):
        return build_compare_report(root)
    sweep = {}
    if (root / SWEEP_FILE).is_file():
        sweep = read_record(root / SWEEP_FILE)
    runs = [r for r in load_runs(root) if not _in_comparison(r, root)]
    beyond_dir = root / "beyond"
    if not runs and not (root / "toy" / "table.json").is_file() and not beyond_dir.is_dir():
        raise FileNotFoundError(
            f"{root} holds no results (no run directory with config.json, no toy/table.json); "
            "give the --out of `otshare reproduce`, `otshare compare` or `otshare train`"
        )
    single = (root / "config.json").is_file()
    quick = bool(sweep.get("quick")) or any(r.name.startswith("quick-") for r in runs)
    doc = Doc(quick)
    if single:
        title = f"otshare: run {root.name}"
    elif sweep:
        title = _sweep_title(sweep.get("experiments", []))
    else:
        title = f"otshare: the runs in {root.name}"
    settings = ("the thesis settings" if "reproduction of the thesis" in title
                else "the experiment's settings")
    doc.add(f"# {title}" + (f" (QUICK: reduced seeds and steps, not {settings})"
                            if quick else ""), "")
    if sweep:
        _header(doc, sweep)
    if quick and sweep:
        doc.add("> QUICK reproduction: fewer seeds and far fewer environment steps than "
                f"{settings}; the verdicts below judge the quick runs, not {settings}.", "")
    unfinished = [r for r in runs if not r.finished]
    if unfinished:
        doc.add(f"{len(unfinished)} unfinished run(s) left out: "
                + ", ".join(r.name for r in unfinished), "")
    beyond_claims = []
    if single:
        single_run(doc, root, runs[0] if runs[0].path == root else load_runs(root)[0])
    else:
        by_exp: dict[str, list[Run]] = {}
        for r in runs:
            by_exp.setdefault(thesis.experiment_of(r), []).append(r)
        _thesis_runs(doc, by_exp)
        requested = sweep.get("experiments") if sweep else [
            name for name in THESIS_EXPERIMENTS
            if by_exp.get(name) or (name == "toy" and (root / "toy" / "table.json").is_file())]
        if "toy" in requested:
            thesis.section_toy(doc, root)
        if "ppo-corner" in requested:
            thesis_ppo.section_ppo(doc, root, by_exp.get("ppo-corner", []))
        if "left-right" in requested:
            thesis.section_left_right(doc, root, by_exp.get("left-right", []))
        if "multicolor" in requested:
            thesis.section_multicolor(doc, root, by_exp.get("multicolor", []))
        beyond_claims = section_beyond(doc, root)
        if by_exp.get("other"):
            _other_runs(doc, root, by_exp["other"])
    body = doc.lines
    doc.lines = []
    if doc.claims:
        counts = {v: sum(c.verdict == v for c in doc.claims) for v in VERDICTS}
        doc.add("## Claims and verdicts", "",
                ", ".join(f"{n} {v}" for v, n in counts.items()) + ". Rules: "
                "docs/reproduce.md (95% stratified bootstrap CIs over seeds, "
                f"{N_BOOT} resamples).", "")
        doc.table(("section", "thesis claim", "thesis", "ours", "verdict", "rule"),
                  [(c.section, c.claim, c.thesis, c.ours, f"**{c.verdict}**", c.rule)
                   for c in doc.claims], "claims of the thesis beside our measurements")
    if beyond_claims:
        counts = {WORDS[v]: sum(c.verdict == v for c in beyond_claims) for v in VERDICTS}
        doc.add("Beyond the thesis: " + ", ".join(f"{n} {v}" for v, n in counts.items())
                + " (section below; rules: docs/beyond.md).", "")
    lines = body[:header_end(body)] + doc.lines + body[header_end(body):]
    path = root / REPORT_FILE
    path.write_text("\n".join(lines).rstrip() + "\n")
    (root / "report.json").write_text(json.dumps({
        "quick": quick,
        "claims": [c.__dict__ for c in doc.claims],
        "beyond_claims": [{**c.__dict__, "verdict": WORDS[c.verdict]} for c in beyond_claims],
        "data": jsonable(doc.data),
    }, indent=2) + "\n")
    return path
