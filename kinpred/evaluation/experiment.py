"""Experiment plans: a matrix of runs trained (or reused) and evaluated into ``results.json`` and a report.

A plan is a TOML file::

    name = "cpu"
    description = "what the plan is for"
    seed = 0                  # sampling noise and the random evaluation subset
    max_eval_windows = 2000   # evaluate a random subset of each split (omit: every window)
    batch_size = 256          # evaluation batch
    epochs = 3                # optional: overrides every run config's train.epochs
    mirror = 0.5              # optional: overrides every run config's train.mirror (the share mirrored, 0-1)
    weight_decay = 0.5        # optional: overrides every run config's train.weight_decay
    max_train_windows = 4000  # optional: overrides every run config's data.max_train_windows
    max_val_windows = 64      # optional: overrides every run config's data.max_val_windows
    animate = "IDD 6D + FK"   # optional: the entry whose prediction the GIF shows
    training_seeds = [0, 1, 2] # optional: train every run once per seed (its config's seed replaced)

    [protocol]                # the evaluation windows (kinpred.data.Protocol fields; defaults: the paper's)
    stride = 3

    [defaults]                # entry fields shared by every entry
    split = "test"

    [[entries]]
    name = "Zero-Vel"         # the row's label
    baseline = "zero_vel"     # or: config = "../cpu/idd_position.toml" (relative to the plan file)
    split = "test"            # test | val | generalization (task 3, the paper's generalization test)
    delayed = false           # evaluate with the partner observed longer (delayed coupling)
    samples = 1
    aggregate = "mean"        # mean | median | best (best is the oracle best of N)
    sampler = "ddim"          # ddim | ddpm (omit: the run's default)
    steps = 10                # sampler steps (omit: the run's default)
    paper = "Zero-Vel"        # the paper's row to print beside this one (kinpred.evaluation.paper)
    compare = "IDD positions" # optional: the entry (or list of entries) this one is compared with
    epochs = 6                # optional: this entry's run trains for so many epochs (beats the plan's epochs)
    partners = "strangers"    # optional: the run's data.partners (strangers: the partner's information taken away)
    run = "idd_6_epochs"      # optional: the run's directory name (default: the config's stem)

Entries of one run (one ``run`` name, by default the config's stem) share it, trained once into
``<out>/runs/<run>``; they must name the same config and agree on ``epochs`` and ``partners``. So a config trained at
two budgets needs a ``run`` name for one of them.

With ``training_seeds`` each run is trained once per seed, into ``<out>/runs/<run>-seed<k>``, and each of its entries
evaluated on each (the same windows and sampling noise): the entry's row holds the mean over the seeds of every figure
(:func:`mean_over_seeds`) and, under ``seeds``, each seed's own row. A training seed moves a model's figures about as
much as many a change does, so a comparison read on one seed can be chance.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import torch

from kinpred.choices import EVALUATION_SPLITS, PARTNERS, SAMPLER_NAMES
from kinpred.devices import resolve_device
from kinpred.errors import KinpredError
from kinpred.evaluation.evaluate import AGGREGATES, evaluate

RESULTS_NAME = "results.json"


@dataclass(frozen=True)
class PlanEntry:
    """One row of the plan: a run (a config to train, or a baseline) and how it is evaluated."""

    name: str
    config: Path | None = None
    baseline: str | None = None
    split: str = "test"
    delayed: bool = False
    samples: int = 1
    aggregate: str = "mean"
    sampler: str | None = None
    steps: int | None = None
    paper: str | None = None
    compare: tuple[str, ...] = ()
    epochs: int | None = None
    partners: str | None = None
    run: str | None = None

    @property
    def run_key(self) -> str:
        """The run directory name: ``run``, else the config's stem, or the baseline's name."""
        if self.run is not None:
            return self.run
        return self.config.stem if self.config is not None else str(self.baseline)


@dataclass(frozen=True)
class Plan:
    name: str
    entries: tuple[PlanEntry, ...]
    description: str = ""
    seed: int = 0
    max_eval_windows: int | None = None
    batch_size: int = 256
    epochs: int | None = None
    mirror: float | None = None
    weight_decay: float | None = None
    max_train_windows: int | None = None
    max_val_windows: int | None = None
    animate: str | None = None
    training_seeds: tuple[int, ...] = ()
    protocol: dict = dataclasses.field(default_factory=dict)
    sweep: dict = dataclasses.field(default_factory=dict)
    path: Path | None = None


_ENTRY_TYPES = {"name": str, "config": str, "baseline": str, "split": str, "delayed": bool, "samples": int,
                "aggregate": str, "sampler": str, "steps": int, "paper": str, "compare": (str, list), "epochs": int,
                "partners": str, "run": str}
_PLAN_TYPES = {"name": str, "description": str, "seed": int, "max_eval_windows": int, "batch_size": int,
               "epochs": int, "mirror": (int, float), "weight_decay": (int, float), "max_train_windows": int,
               "max_val_windows": int, "animate": str, "training_seeds": list, "protocol": dict, "defaults": dict,
               "sweep": dict, "entries": list}
_PROTOCOL_TYPES = {"source_fps": (int, float), "fps": (int, float), "observed": int, "future": int, "stride": int}


def _checked(table: dict, types: dict, where: str, path: Path) -> dict:
    """``table`` with every key known and every value of its type (bools are not ints)."""
    if not isinstance(table, dict):
        raise KinpredError(f"{where} must be a table", path=path)
    for key, value in table.items():
        if key not in types:
            raise KinpredError(f"unknown key {where}.{key} (known: {', '.join(sorted(types))})", path=path)
        expected = types[key]
        if isinstance(value, bool) and expected is not bool or not isinstance(value, expected):
            raise KinpredError(f"{where}.{key} has the wrong type: {value!r}", path=path)
    return table


def _entry(table: dict, defaults: dict, where: str, path: Path) -> PlanEntry:
    from kinpred.training.config import range_violation

    values = {**defaults, **_checked(table, _ENTRY_TYPES, where, path)}
    if "name" not in values:
        raise KinpredError(f"{where} has no name", path=path)
    if ("config" in values) == ("baseline" in values):
        raise KinpredError(f"{where} ({values['name']}) needs exactly one of config and baseline", path=path)
    if "config" in values:
        config = Path(values["config"])
        values["config"] = config if config.is_absolute() else (path.parent / config).resolve()
        if not values["config"].is_file():
            raise KinpredError(f"{where}.config: run config {values['config']} not found", path=path)
    if values.get("baseline") not in (None, "zero_vel", "const_vel"):
        raise KinpredError(f"{where}.baseline must be zero_vel or const_vel, got {values['baseline']!r}", path=path)
    if values.get("split", "test") not in EVALUATION_SPLITS:
        raise KinpredError(f"{where}.split must be one of {', '.join(EVALUATION_SPLITS)}, "
                           f"got {values['split']!r}", path=path)
    if values.get("aggregate", "mean") not in AGGREGATES:
        raise KinpredError(f"{where}.aggregate must be one of {', '.join(AGGREGATES)}", path=path)
    if values.get("sampler", "ddim") not in SAMPLER_NAMES:
        raise KinpredError(f"{where}.sampler must be one of {', '.join(SAMPLER_NAMES)}, got {values['sampler']!r}",
                           path=path)
    if values.get("samples", 1) < 1 or values.get("steps", 1) < 1:
        raise KinpredError(f"{where}: samples and steps must be at least 1", path=path)
    if "epochs" in values and ("baseline" in values or range_violation("train", "epochs", values["epochs"])):
        raise KinpredError(f"{where}.epochs must be at least 1, and only for a run config", path=path)
    if "partners" in values and ("baseline" in values or values["partners"] not in PARTNERS):
        raise KinpredError(f"{where}.partners must be one of {', '.join(PARTNERS)}, and only for a run config, "
                           f"got {values['partners']!r}", path=path)
    if "run" in values and ("baseline" in values or not values["run"].replace("_", "").replace("-", "").isalnum()):
        raise KinpredError(f"{where}.run must be a name of letters, digits, '_' and '-', and only for a run config, "
                           f"got {values['run']!r}", path=path)
    compare = values.get("compare", [])
    values["compare"] = tuple([compare] if isinstance(compare, str) else compare)
    if not all(isinstance(name, str) for name in values["compare"]):
        raise KinpredError(f"{where}.compare must be an entry name or a list of them", path=path)
    return PlanEntry(**values)


def load_plan(path: str | Path) -> Plan:
    """A :class:`Plan` from a TOML file; unknown keys, wrong types and bad references raise KinpredError."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise KinpredError("plan file not found", path=path) from None
    except tomllib.TOMLDecodeError as error:
        raise KinpredError(f"not valid TOML: {error}", path=path) from None
    _checked(document, _PLAN_TYPES, "plan", path)
    defaults = _checked(document.pop("defaults", {}), _ENTRY_TYPES, "defaults", path)
    protocol = _checked(document.pop("protocol", {}), _PROTOCOL_TYPES, "protocol", path)
    if "sweep" in document:  # the interaction experiment (kinpred.evaluation.sweep)
        from kinpred.evaluation.sweep import checked_sweep

        document["sweep"] = checked_sweep(document["sweep"], path)
    tables = document.pop("entries", [])
    if not tables:
        raise KinpredError("the plan has no [[entries]]", path=path)
    entries = tuple(_entry(table, defaults, f"entries[{i}]", path) for i, table in enumerate(tables))
    names = [entry.name for entry in entries]
    if len(set(names)) != len(names):
        raise KinpredError("entry names must be unique", path=path)
    training_by_run = {}
    for entry in entries:
        for other in entry.compare:
            if other not in names:
                raise KinpredError(f"entry {entry.name!r} compares with unknown entry {other!r}", path=path)
        training = (entry.config, entry.epochs, entry.partners)
        if training_by_run.setdefault(entry.run_key, training) != training:
            raise KinpredError(f"entry {entry.name!r} shares the run {entry.run_key!r} with an entry of another "
                               "config, other epochs or other partners (give one of them its own run = \"...\")",
                               path=path)
    if document.get("animate") is not None and document["animate"] not in names:
        raise KinpredError(f"animate names unknown entry {document['animate']!r}", path=path)
    _check_overrides(document, path)
    if "training_seeds" in document:
        document["training_seeds"] = checked_training_seeds(document["training_seeds"], path)
    if "name" not in document:
        document["name"] = path.stem
    return Plan(entries=entries, protocol=protocol, path=path, **document)


def _check_overrides(document: dict, path: Path) -> None:
    """Each run-config key the plan sets (PLAN_OVERRIDES) within the range a run config allows; those a plan may
    write as an int or a float (_PLAN_TYPES) as floats."""
    from kinpred.training.config import range_violation

    for section, key in PLAN_OVERRIDES:
        if key not in document:
            continue
        must = range_violation(section, key, document[key])
        if must is not None:
            raise KinpredError(f"plan.{key} must be {must} (it sets every run's {section}.{key}), "
                               f"got {document[key]!r}", path=path)
        if _PLAN_TYPES[key] == (int, float):
            document[key] = float(document[key])


def checked_training_seeds(seeds, path: Path | None = None, where: str = "plan.training_seeds") -> tuple[int, ...]:
    """``seeds`` as a tuple, or KinpredError (naming ``where``) unless a non-empty list of distinct integers >= 0."""
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds) \
            or len(set(seeds)) != len(seeds):
        raise KinpredError(f"{where} must be a non-empty list of distinct integers >= 0, got {seeds!r}", path=path)
    return tuple(seeds)


def entry_seeds(plan: Plan, entry: PlanEntry) -> tuple[int | None, ...]:
    """The training seeds an entry is trained and evaluated with: the plan's ``training_seeds`` for a learned entry,
    else (None,), one run of the config's own seed (a baseline: no training at all)."""
    return plan.training_seeds if entry.baseline is None and plan.training_seeds else (None,)


def evaluation_protocol(plan: Plan):
    """The :class:`kinpred.data.protocol.Protocol` of the plan's evaluation windows."""
    from kinpred.data.protocol import Protocol

    return Protocol(**plan.protocol)


# The run-config keys a plan may set for every run, (section, key); the plan's field has the key's name.
PLAN_OVERRIDES = (("train", "epochs"), ("train", "mirror"), ("train", "weight_decay"), ("data", "max_train_windows"),
                  ("data", "max_val_windows"))


def plan_overrides(plan: Plan) -> dict[str, dict]:
    """{section: {key: value}} of the run-config keys ``plan`` sets (PLAN_OVERRIDES that are not None)."""
    overrides: dict[str, dict] = {}
    for section, key in PLAN_OVERRIDES:
        if getattr(plan, key) is not None:
            overrides.setdefault(section, {})[key] = getattr(plan, key)
    return overrides


def entry_config(entry: PlanEntry, plan: Plan, seed: int | None = None):
    """The entry's RunConfig with the plan's overrides (:func:`plan_overrides`) applied, then the entry's
    epochs and partners, and the training ``seed`` (None: the config's)."""
    from kinpred.training.config import load_config

    config = load_config(entry.config)
    overrides = plan_overrides(plan)
    if entry.epochs is not None:
        overrides.setdefault("train", {})["epochs"] = entry.epochs
    if entry.partners is not None:
        overrides.setdefault("data", {})["partners"] = entry.partners
    for section, values in overrides.items():
        config = dataclasses.replace(config, **{section: dataclasses.replace(getattr(config, section), **values)})
    return config if seed is None else dataclasses.replace(config, seed=seed)


def _is_finished(run_dir: Path, config) -> bool:
    """True if ``run_dir`` holds a checkpoint of ``config`` trained for all its epochs."""
    from kinpred.training.checkpoint import CHECKPOINT_NAME, load_checkpoint
    from kinpred.training.config import config_from_dict, config_to_dict

    checkpoint = run_dir / CHECKPOINT_NAME
    if not checkpoint.is_file():
        return False
    state = load_checkpoint(checkpoint)
    saved = config_from_dict(tomllib.loads(state["config_toml"]), checkpoint)
    return config_to_dict(saved) == config_to_dict(config) and int(state["epoch"]) >= config.train.epochs


def run_directory(entry: PlanEntry, runs_dir: Path, seed: int | None = None, config=None) -> Path:
    """Where the entry's run trains: ``<runs>/<run>``, or ``<runs>/<run>-seed<k>`` for training seed k, unless
    that is unfinished and ``<runs>/<run>`` holds ``config`` finished (the plan run before without training seeds,
    the config's seed k): that run is the seed's."""
    if seed is None:
        return runs_dir / entry.run_key
    seeded = runs_dir / f"{entry.run_key}-seed{seed}"
    if config is not None and not _is_finished(seeded, config) and _is_finished(runs_dir / entry.run_key, config):
        return runs_dir / entry.run_key
    return seeded


def checked_entry_config(entry: PlanEntry, plan: Plan, seed: int | None = None):
    """:func:`entry_config`, or KinpredError (naming the config) where its windows are not the plan's."""
    config, protocol = entry_config(entry, plan, seed), evaluation_protocol(plan)
    data = config.data
    if (data.observed, data.future, data.fps) != (protocol.observed, protocol.future, protocol.fps):
        raise KinpredError(f"run {config.name} uses {data.observed}+{data.future} frames at {data.fps:g} fps "
                           f"but the plan evaluates {protocol.observed}+{protocol.future} at {protocol.fps:g}",
                           path=entry.config)
    return config


def train_ahead(plan: Plan, data_dir: Path, runs_dir: Path, jobs: int, progress: bool = True) -> None:
    """Train every unfinished run of ``plan`` (each learned entry, each training seed) ``jobs`` at a time, each in a
    process of its own on one CPU thread, so that :func:`run_plan` then finds them finished. The runs are those
    the plan would train one after the other, bit for bit (one thread each)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm.auto import tqdm

    pending = {}
    for entry in (entry for entry in plan.entries if entry.baseline is None):
        for seed in entry_seeds(plan, entry):
            config = checked_entry_config(entry, plan, seed)
            run_dir = run_directory(entry, runs_dir, seed, config)
            if not _is_finished(run_dir, config):
                pending.setdefault(run_dir, config)
    if not pending:
        return
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(_train_on_one_thread, config, data_dir, run_dir) for run_dir, config in pending.items()]
        try:
            for future in tqdm(as_completed(futures), total=len(futures), desc=f"training, {jobs} at a time",
                               unit="run", disable=not progress):
                future.result()
        except BaseException:   # a run failed (or Ctrl-C): start no other (those running finish)
            for future in futures:
                future.cancel()
            raise


def _train_on_one_thread(config, data_dir: Path, run_dir: Path) -> None:
    import torch

    torch.set_num_threads(1)
    _train_or_resume(config, data_dir, run_dir, "cpu", progress=False)


def _train_or_resume(config, data_dir: Path, run_dir: Path, device: str, progress: bool) -> None:
    """Train ``config`` into ``run_dir``, resuming the checkpoint an interrupted training left there."""
    from kinpred.training import train
    from kinpred.training.checkpoint import CHECKPOINT_NAME

    train(config, data_dir, run_dir, device=device, resume=(run_dir / CHECKPOINT_NAME).is_file(), progress=progress)


def obtain_run(entry: PlanEntry, plan: Plan, data_dir: Path, runs_dir: Path, device: str, progress: bool,
               windows=None, seed: int | None = None):
    """The entry's :class:`kinpred.training.Run` and its directory: a baseline (on the tree and roles of ``windows``,
    the entry's evaluation WindowSet; no directory), a finished run reused, or one trained now (with training
    ``seed``: None, the config's; :func:`run_directory`).

    An unfinished run of the same config is resumed; a run directory holding a different config is an
    error (kinpred never overwrites a run).
    """
    from kinpred.training import baseline_run, load_run

    if entry.baseline is not None:
        return baseline_run(entry.baseline, evaluation_protocol(plan), windows.skeleton_parents,
                            resolve_device(device), windows.roles), None
    config = checked_entry_config(entry, plan, seed)
    run_dir = run_directory(entry, runs_dir, seed, config)
    if not _is_finished(run_dir, config):
        _train_or_resume(config, data_dir, run_dir, device, progress)
    return load_run(run_dir, device=resolve_device(device)), run_dir


def evaluation_indices(count: int, limit: int | None, seed: int) -> torch.Tensor:
    """(M,) a seeded random subset of ``limit`` of ``count`` windows, sorted; all of them if limit is None."""
    if limit is None or limit >= count:
        return torch.arange(count)
    generator = torch.Generator().manual_seed(seed)
    return torch.randperm(count, generator=generator)[:limit].sort().values


def data_source(data_dir: str | Path):
    """The :class:`kinpred.evaluation.report.DataSource` of the dataset at ``data_dir``: its description's name,
    whether it has HHI-Assist's layout, and whether ``kinpred synth`` generated it."""
    from kinpred.data.synth.dataset import read_settings
    from kinpred.data.windows import dataset_description
    from kinpred.evaluation.report import DataSource

    description = dataset_description(Path(data_dir))
    return DataSource(description.name, description.builtin, read_settings(data_dir) is not None)


@dataclass
class PlanResults:
    """rows: the :func:`kinpred.evaluation.evaluate` rows plus ``name``, ``paper``, ``compare``,
    ``baseline``, ``config``; runs: the Run of each entry by name; windows: the WindowSet of each split;
    source: what the data are (:func:`data_source`)."""

    rows: list[dict]
    runs: dict[str, object]
    windows: dict[str, object]
    source: object


def run_plan(plan: Plan, data_dir: str | Path, out_dir: str | Path, device: str = "auto",
             progress: bool = True, jobs: int = 1) -> PlanResults:
    """Train or reuse every run of ``plan`` (once per training seed; with ``jobs`` > 1 that many at a time on the
    CPU first, :func:`train_ahead`), evaluate every entry, write ``<out>/results.json``."""
    from kinpred.data import load_windows
    from kinpred.evaluation.seeds import mean_over_seeds
    from kinpred.training.trainer import training_budget

    data_dir, out_dir = Path(data_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if jobs > 1:
        if resolve_device(device).type != "cpu":
            raise KinpredError(f"{jobs} trainings at a time run on the CPU, not on {device}: give --device cpu")
        train_ahead(plan, data_dir, out_dir / "runs", jobs, progress)
    protocol = evaluation_protocol(plan)
    runs: dict[str, object] = {}
    by_key: dict[tuple, object] = {}
    windows: dict[str, object] = {}
    rows = []
    for entry in plan.entries:
        if entry.split not in windows:
            windows[entry.split] = load_windows(data_dir, EVALUATION_SPLITS[entry.split], protocol,
                                                progress=progress)
        split_windows = windows[entry.split]
        indices = evaluation_indices(len(split_windows), plan.max_eval_windows, plan.seed)
        seeds = entry_seeds(plan, entry)
        seeded_rows = []
        for seed in seeds:
            if (entry.run_key, seed) not in by_key:
                by_key[entry.run_key, seed] = obtain_run(entry, plan, data_dir, out_dir / "runs", device, progress,
                                                         split_windows, seed)
            run, run_dir = by_key[entry.run_key, seed]
            runs.setdefault(entry.name, run)   # the first seed's: the example window's
            if tuple(run.roles) != tuple(split_windows.roles):
                raise KinpredError(f"entry {entry.name}: run {run.name} predicts the agents {', '.join(run.roles)}; "
                                   f"the dataset has {', '.join(split_windows.roles)}", path=data_dir)
            row = evaluate(run, split_windows, samples=entry.samples, aggregate=entry.aggregate, steps=entry.steps,
                           delayed=entry.delayed, batch_size=plan.batch_size, progress=progress, split=entry.split,
                           indices=indices, seed=plan.seed, sampler=entry.sampler)
            budget = None if run_dir is None else training_budget(run_dir)
            seeded_rows.append({"training": budget, **row})
        row = seeded_rows[0] if seeds == (None,) else {
            **mean_over_seeds(seeded_rows), "training_seeds": list(seeds),
            "seeds": [{"training_seed": seed, **seeded} for seed, seeded in zip(seeds, seeded_rows)]}
        rows.append({"name": entry.name, "paper": entry.paper, "compare": list(entry.compare),
                     "baseline": entry.baseline is not None,
                     "config": None if entry.config is None else str(entry.config), **row})
        write_results(out_dir / RESULTS_NAME, rows)
    return PlanResults(rows, runs, windows, data_source(data_dir))


def write_results(path: Path, rows: list[dict]) -> Path:
    """``results.json``: the list of rows, indented."""
    path.write_text(json.dumps(rows, indent=1) + "\n")
    return path


def read_results(path: str | Path) -> list[dict]:
    """The rows of a ``results.json``."""
    path = Path(path)
    try:
        rows = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise KinpredError(f"cannot read results: {error}", path=path) from None
    if not isinstance(rows, list):
        raise KinpredError("results.json must hold a list of rows", path=path)
    return rows



def animated_window_index(windows, indices: torch.Tensor, seed: int, candidates: int = 256) -> int:
    """A window worth watching: among ``candidates`` random ones of ``indices``, the one whose ground-truth
    future moves most (the largest Zero-Vel error, pelvis-aligned)."""
    from kinpred.evaluation.metrics import pose_errors_mm

    chosen = indices[evaluation_indices(len(indices), candidates, seed)]
    observed = windows.protocol.observed
    motion = sum(pose_errors_mm(state.positions[:, observed:], state.positions[:, observed - 1:observed]
                                .expand_as(state.positions[:, observed:])).mean(dim=1)
                 for state in windows.get(chosen))
    return int(chosen[int(motion.argmax())])


@dataclass
class ExampleWindow:
    """One test window predicted by one entry, for the GIF and the demo's export.

    truth: one state per agent (the windows' roles) with (1, T, ...) frames; predicted: their futures with
    (1, F, ...) frames.
    """

    entry: PlanEntry
    run: object
    windows: object
    index: int
    truth: tuple
    predicted: tuple

    @property
    def take(self):
        return self.windows.takes[int(self.windows.window_take[self.index])]

    @property
    def start(self) -> int:
        """The window's first frame in its take, at the protocol rate."""
        return int(self.windows.window_start[self.index])


def predict_example_window(results: PlanResults, plan: Plan) -> ExampleWindow | None:
    """The prediction of ``plan.animate`` (default: the first learned plain test entry) on the test window
    of :func:`animated_window_index`; None when the plan has no such entry."""
    from kinpred.evaluation.evaluate import predict_future

    learned = [e for e in plan.entries if e.baseline is None and e.split == "test" and not e.delayed]
    name = plan.animate or (learned[0].name if learned else None)
    if name is None:
        return None
    entry = next(e for e in plan.entries if e.name == name)
    windows = results.windows[entry.split]
    index = animated_window_index(windows, evaluation_indices(len(windows), plan.max_eval_windows, plan.seed),
                                  plan.seed)
    truth = windows.get(torch.tensor([index]))
    with torch.random.fork_rng(), torch.no_grad():
        torch.manual_seed(plan.seed)
        aggregate = "mean" if entry.aggregate == "best" else entry.aggregate
        predicted, _ = predict_future(results.runs[name], truth, entry.samples, aggregate, entry.steps,
                                      entry.delayed, entry.sampler)
    return ExampleWindow(entry, results.runs[name], windows, index, truth,
                         tuple(state.to("cpu") for state in predicted))


def write_figures(results: PlanResults, plots_dir: str | Path, example: ExampleWindow | None = None) -> dict[str, Path]:
    """The report's pictures into ``plots_dir``: MPJPE against horizon (test split), the link-length
    traces (the paper's Fig. 4) and, given an example window, its GIF, each labeled with the data
    (``results.source``). Returns caption -> file."""
    from kinpred.evaluation.plots import animate_window, plot_link_length_traces, plot_mpjpe_vs_horizon
    from kinpred.evaluation.report import is_main_row

    source = results.source
    plots_dir = Path(plots_dir)
    plots_dir.mkdir(parents=True, exist_ok=True)
    test_rows = [row for row in results.rows if row["split"] == "test"]
    main_rows = [row for row in test_rows if is_main_row(row)]
    images = {}
    if test_rows:
        images["MPJPE against horizon, test split"] = plot_mpjpe_vs_horizon(
            test_rows, plots_dir / "mpjpe_vs_horizon.png", source.note)
    if main_rows:
        images["Link-length variation over observed and predicted frames (cf. the paper's Fig. 4)"] = \
            plot_link_length_traces(main_rows, plots_dir / "link_length_traces.png", source.note)
    if example is not None:
        protocol = example.windows.protocol
        roles = example.windows.roles
        truth = {agent: state.positions[0].numpy() for agent, state in zip(roles, example.truth)}
        prediction = {agent: state.positions[0].numpy() for agent, state in zip(roles, example.predicted)}
        caption = (f"{example.entry.name} on one test window (take {example.take.name}, "
                   f"frame {example.start} at {protocol.fps:g} fps)")
        images[caption] = animate_window(truth, prediction, protocol.observed, example.windows.skeleton_parents,
                                         protocol.fps, plots_dir / "window.gif",
                                         title=f"{example.entry.name} ({source.data})")
    return images


def run_experiment(plan: Plan, data_dir: str | Path, out_dir: str | Path, device: str = "auto",
                   progress: bool = True, jobs: int = 1) -> Path:
    """Run ``plan`` (:func:`run_plan`), draw its figures and write ``<out>/report.md``; returns the report."""
    import time

    from kinpred.evaluation.report import write_report

    started = time.perf_counter()
    out_dir = Path(out_dir)
    results = run_plan(plan, data_dir, out_dir, device, progress, jobs)
    images = write_figures(results, out_dir / "plots", predict_example_window(results, plan))
    facts = [f"Plan `{plan.path or plan.name}` on data `{data_dir}`; "
             f"evaluation windows: {', '.join(f'{s}: {len(w)}' for s, w in results.windows.items())}"
             + (f" (a random {plan.max_eval_windows} of each evaluated)" if plan.max_eval_windows else ""),
             f"Training and evaluation took {time.perf_counter() - started:.0f} s (runs reused where finished)."]
    overrides = [f"{section}.{key} = {value:g}" for section, values in plan_overrides(plan).items()
                 for key, value in values.items()]
    if overrides:
        facts.insert(1, f"The plan sets for every run config: {', '.join(overrides)}.")
    if plan.training_seeds:
        facts.insert(1, "Every learned row is the mean over runs trained with the seeds "
                     f"{', '.join(str(seed) for seed in plan.training_seeds)} (*Training seeds*, below).")
    return write_report(out_dir / "report.md", results.rows, f"kinpred experiment: {plan.name}",
                        description=plan.description, facts=facts, source=results.source,
                        images={caption: str(path.relative_to(out_dir)) for caption, path in images.items()})
