"""Reading the workflow config: one YAML file whose sections the library stages read."""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from hjcp.core.schema import ConfigError


def load_config(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        config = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from exc
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: the config must be a mapping of sections, got {type(config).__name__}")
    return config


def running_system(config: dict) -> str:
    """The ``env.system`` a config runs (the default system where it names none)."""
    from hjcp.systems import DEFAULT_SYSTEM

    return (config.get("env") or {}).get("system", DEFAULT_SYSTEM)


def training_recipe(config: dict) -> dict:
    """The ``train:`` settings a run trains with, as DDPGConfig's fields (``hjcp.learn.config.recipe_fields``):
    its system's ``recipes`` entry, overridden key by key by ``train:`` (``validation:`` key by key too).

    Only the running system's recipe is read, so a key tuned for one system
    never reaches another. A config without a recipe for the running system is
    an error, as its members would silently train on the dataclass defaults. A
    validated config always has recipes (the schema's default is config.yaml's
    highway recipe, so a minimal file for the CLI trains as the workflow does);
    only an unvalidated mapping with none, of the default system, gives the
    dataclass defaults. A key that needs a method the system lacks
    (``hjcp.systems.RECIPE_HOOKS``), such as ``progress_weight`` on a system
    without ``progress(x, u)``, is an error too.
    """
    from hjcp.learn.config import recipe_fields
    from hjcp.systems import DEFAULT_SYSTEM, recipe_problems

    system = running_system(config)
    recipes = config.get("recipes") or {}
    if system not in recipes and (recipes or system != DEFAULT_SYSTEM):
        raise ConfigError(f"recipes: no training recipe for system {system!r} (the config has recipes for "
                          f"{sorted(recipes)}); add recipes.{system}, as configs/double_integrator.yaml does for "
                          "its system")
    own, train = recipes.get(system) or {}, config.get("train") or {}
    merged = {**own, **train}
    if "validation" in own or "validation" in train:  # key by key, as snakemake --configfile merges sections
        merged["validation"] = {**(own.get("validation") or {}), **(train.get("validation") or {})}
    try:
        recipe = recipe_fields(merged, f"recipes.{system} with train")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    problems = recipe_problems(system, recipe)
    if problems:
        raise ConfigError("; ".join(problems))
    return recipe


def checkpoint_selection(config: dict) -> dict:
    """What a member's checkpoint choice reads beyond its recipe: under the curve rule (``validation.rule:
    curve``), the alphas (the recipe's ``validation.alphas``, or else the alpha grid) and
    ``quality.max_violation`` on which each validation judges the member's alpha curve; under the success rule,
    nothing (it validates at ``validation.alpha`` alone). The train rule and ``hjcp train`` both pass this to
    ``train_member``, so changing either key retrains exactly the members it changes, and a recipe with
    ``validation.alphas`` leaves the members alone when the grid changes."""
    from hjcp.learn.config import DDPGConfig

    recipe = training_recipe(config)
    if recipe.get("select_by", DDPGConfig.__dataclass_fields__["select_by"].default) != "curve":
        return {}
    alphas = recipe.get("eval_alphas") or config["alphas"]
    return {"alphas": [float(a) for a in alphas], "max_violation": float(config["quality"]["max_violation"])}


# -- the key tables of docs/config.md, generated from the schema ------------------------------------

def closed_loop_settings(config: dict) -> dict:
    """The settings of every calibration by rollouts (``hjcp.safety.closed_loop.ClosedLoopSettings``), as the
    rules that run one take them: the deployment section without ``modes`` (which plans, and calibrates
    nothing), sorted, so that neither a change of the deployment target's modes nor key order reruns one."""
    section = config["deployment"]
    return {k: section[k] for k in sorted(section) if k != "modes"}


def _shown(value) -> str:
    """A default as a config file writes it, in YAML's one-line form."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1000).strip()
    return f"`{text.removesuffix('...').strip()}`"


def _meaning(node: dict) -> str:
    return " ".join(str(node.get("description", "")).split()).replace("|", "\\|")


def key_table() -> str:
    """Every key of the workflow config but the training fields (``training_key_table``): key, default and
    meaning, read from the schema, whose defaults are config.yaml's."""
    from hjcp.core.schema import SCHEMA

    schema = yaml.safe_load(SCHEMA.read_text())
    rows = ["| key | default | meaning |", "|---|---|---|"]

    def walk(properties: dict, where: str) -> None:
        for key, node in properties.items():
            path = f"{where}.{key}" if where else key
            if key in ("recipes", "train") and not where:
                rows.append(f"| `{path}` | see below | {_meaning(node)} |")
            elif node.get("properties"):
                walk(node["properties"], path)
                if node.get("additionalProperties") is not False:  # env: the system's own options
                    rows.append(f"| `{path}.<option>` | the system's | {_meaning(node)} |")
            else:
                rows.append(f"| `{path}` | {_shown(node.get('default'))} | {_meaning(node)} |")

    walk(schema["properties"], "")
    return "\n".join(rows) + "\n"


def training_key_table() -> str:
    """Every key of a training recipe (``train:``, ``recipes.<system>``) with hjcp.DDPGConfig's default, in the
    config's form (``validation`` as one section): key, default and meaning, read from the schema."""
    import dataclasses

    from hjcp.core.schema import SCHEMA
    from hjcp.learn.config import RUNTIME_FIELDS, VALIDATION_FIELDS, DDPGConfig, recipe_section

    schema = yaml.safe_load(SCHEMA.read_text())["properties"]["train"]["properties"]
    fields = {k: v for k, v in dataclasses.asdict(DDPGConfig()).items() if k not in RUNTIME_FIELDS}
    defaults = recipe_section(fields)
    every = {**dict.fromkeys(VALIDATION_FIELDS), **defaults["validation"]}  # the other rule's keys: unset
    rows = ["| key | default | what it does |", "|---|---|---|"]
    for key, node in schema.items():
        if key == "validation":
            for sub, subnode in node["properties"].items():
                rows.append(f"| `validation.{sub}` | {_shown(every[sub])} | {_meaning(subnode)} |")
        else:
            rows.append(f"| `{key}` | {_shown(defaults[key])} | {_meaning(node)} |")
    return "\n".join(rows) + "\n"


GENERATED = {"keys": key_table, "training keys": training_key_table}


def generated_docs(text: str) -> str:
    """``text`` (docs/config.md) with each generated block, between ``<!-- generated: NAME -->`` and
    ``<!-- end of generated: NAME -->``, written anew from the schema."""
    for name, table in GENERATED.items():
        begin, end = f"<!-- generated: {name} (python -m hjcp.pipeline.config docs/config.md) -->\n", \
            f"<!-- end of generated: {name} -->"
        if text.count(begin) != 1 or text.count(end) != 1:
            raise ValueError(f"the text has no generated block {name!r} (or more than one)")
        head, rest = text.split(begin)
        text = head + begin + table() + end + rest.split(end, 1)[1]
    return text


if __name__ == "__main__":  # python -m hjcp.pipeline.config docs/config.md: regenerate its key tables
    import sys

    from hjcp.core.files import atomic_write

    target = Path(sys.argv[1])
    updated = generated_docs(target.read_text())
    atomic_write(target, lambda tmp: Path(tmp).write_text(updated))
