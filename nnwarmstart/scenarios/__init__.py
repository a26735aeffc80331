"""Planning scenarios: the record, the generator (path first, then the world), storage and readers."""

from .files import load, save
from .generator import FRAMES, generate, generate_one, iter_generate
from .paper import read_paper_dataset, read_paper_file
from .scenario import CATEGORIES, CATEGORY_NAMES, REFERENCE_POSES, Scenario, category_index
from .sources import GeneratedScenario, ScenarioFile, ScenarioSource
from .storage import SPLITS, generate_dataset, load_split, write_scenarios

__all__ = ["CATEGORIES", "CATEGORY_NAMES", "FRAMES", "REFERENCE_POSES", "SPLITS", "GeneratedScenario", "Scenario",
           "ScenarioFile", "ScenarioSource", "category_index", "generate", "generate_dataset", "generate_one",
           "iter_generate", "load", "load_split", "read_paper_dataset", "read_paper_file", "save", "write_scenarios"]
