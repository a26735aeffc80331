"""Planning scenarios: the record, the generator (path first, then the world), storage and readers."""

from .files import load, save
from .generator import FRAMES, generate, generate_one, iter_generate
from .paper import read_paper_dataset, read_paper_file
from .mixes import MIXES, mix_cycle, parse_mix
from .scenario import (ALL_CATEGORIES, CATEGORIES, CATEGORY_NAMES, FAMILIES, REFERENCE_POSES, TIGHT_CATEGORIES,
                       TIGHT_SUFFIX, Scenario, category_index)
from .sources import GeneratedScenario, ScenarioFile, ScenarioSource
from .storage import SPLITS, generate_dataset, load_split, split_categories, write_scenarios

__all__ = ["ALL_CATEGORIES", "CATEGORIES", "CATEGORY_NAMES", "FAMILIES", "FRAMES", "MIXES", "REFERENCE_POSES", "SPLITS",
           "TIGHT_CATEGORIES", "TIGHT_SUFFIX", "GeneratedScenario", "Scenario", "ScenarioFile", "ScenarioSource",
           "category_index", "generate", "generate_dataset", "generate_one", "iter_generate", "load", "load_split",
           "mix_cycle", "parse_mix", "read_paper_dataset", "read_paper_file", "save", "split_categories",
           "write_scenarios"]
